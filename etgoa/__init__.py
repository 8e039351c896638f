"""etgoa: the tools, the top floor of the house (docs/architecture.md).

    etgoa.cli          the `etgoa` command line (it also starts `companion` and `sitl_sim`)
    etgoa.commands     its subcommands: validate, episode, experiment, run, gcs, dashboard, replay, plot, tlog
    etgoa.experiments  the paper's experiments (in-process truth world + core, or over MAVLink)
    etgoa.dashboard    the live web page over the zenoh feed
    etgoa.feed_view, etgoa.feed_text   what a ground station makes of the feed, and how it prints it
    etgoa.processes    starting and stopping the processes of a run on loopback

The tools may import every floor below: the ground floor (`mission_specs`, `etgoa_msgs`) and the
onboard agent and the vehicle (`companion`, `sitl_sim`). Nothing below imports them.
"""
