//! ROS 1 bag format 2.0 (reader and writer).
