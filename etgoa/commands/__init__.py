"""The `etgoa` subcommands that are neither the companion nor the SITL: validate, episode, run, gcs."""
