"""Bag I/O: rosbag2-compatible MCAP writing and reading, bulk CDR codecs, message definitions."""
