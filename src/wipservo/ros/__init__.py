"""ROS 2 interoperability: runs as MCAP of ROS 2 messages (:mod:`.mcap_io`) and ROS 2's
message types on DDS (:mod:`.dds`, Cyclone DDS), without a ROS installation.

Importing this package imports neither ``mcap`` nor ``cyclonedds``; the submodules need
the ``ros`` extra (``pip install 'wipservo[ros]'``).
"""
