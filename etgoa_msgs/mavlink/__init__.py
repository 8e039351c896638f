"""The MAVLink layer both sides share: the generated dialect, links, signing, STATUSTEXT, modes, tlogs.

etgoa.py is generated from etgoa.xml (ArduPilot's dialect plus the ETGOA_* sensing and
lockstep messages) by generate.py. The vehicle's own services live in `sitl_sim.services`.
"""
import os

os.environ.setdefault("MAVLINK20", "1")  # before any pymavlink import: we speak MAVLink 2
