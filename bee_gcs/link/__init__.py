"""MAVLink links to vehicles. Knows vehicles by sysid; nothing of missions or plans."""
