"""The live twin (docs/live.md): the robot's stream received over a transport, decoded into the rows of a log,
the twin kept in step with it, its prediction ahead, and the detector of a robot leaving the twin; a fake robot to
test against.

* :mod:`.keys`: the two key schemes a ROS 2 robot reaches Zenoh by (zenoh-bridge-ros2dds, rmw_zenoh);
* :mod:`.transport`: Eclipse Zenoh sessions (the only module that imports zenoh);
* :mod:`.decode`: CDR payloads into messages with rosbags' typestore, and what could not be decoded, counted;
* :mod:`.source`: the live and the bag-played sources, their bounded queue, the session's store of messages;
* :mod:`.predict`: the twin kept in step (restarts every segment) and its prediction ahead;
* :mod:`.detect`: the chi-square and CUSUM tests of the innovations, thresholds from a false-alarm rate;
* :mod:`.faults`, :mod:`.robot`: ``live fake-robot``, a twin run as the robot with faults injected;
* :mod:`.session`, :mod:`.view`: ``live``, the session and its Rerun view.

``mecanum-twin live`` without the ``live`` extra says what to install.
"""
