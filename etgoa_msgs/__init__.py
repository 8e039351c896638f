"""How the parts talk: the wire contracts every process shares, like a ROS `*_msgs` package, with the
little transport code both ends need to speak them.

    mavlink/        the ETGOA MAVLink dialect (etgoa.xml, generated etgoa.py), links (UDP, TCP,
                    serial), received frames as records, signing, STATUSTEXT, modes, tlogs
    feed_schema     the zenoh feed's key expressions, payloads and their bounded decoding
    zenoh_config    zenoh sessions and routers: loopback endpoints, no multicast scouting, TLS/auth
    ports           free loopback ports for processes and sessions

The ground floor beside `mission_specs` (docs/architecture.md): imports nothing of ours.
"""
