"""MCAP / rosbag2 reading and writing: knows CDR and schemas, not the physics."""
