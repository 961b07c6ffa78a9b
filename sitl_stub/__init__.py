"""MAVLink vehicles (ArduCopter 4.x and PX4 dialects) with multirotor kinematics, for CI.

An independent implementation of the vehicle side: it imports nothing from bee_gcs.
"""
