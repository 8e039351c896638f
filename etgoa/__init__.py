"""etgoa: the parts both sides share (`mission_specs.model`, `etgoa_msgs.mavlink`) and the tools around them.

    mission_specs.model        the mission model: spec, goals, hazards, transition kernel, policies, geo frame
    etgoa_msgs.mavlink      the dialect, links, signing, STATUSTEXT, modes, tlogs
    etgoa.experiments  the paper's experiments (in-process truth world + core, or over MAVLink)
    etgoa.commands     the `etgoa` subcommands that are neither the companion nor the SITL
    etgoa.cli          the `etgoa` command line

`companion` (the onboard agent) and `sitl_sim` (the simulated vehicle) import only
`mission_specs.model` and `etgoa_msgs.mavlink`; docs/architecture.md draws the rule.
"""
