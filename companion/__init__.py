"""The onboard ET-GOA companion: the pure core (core, belief, goa, surprise) and the live agent around it."""
