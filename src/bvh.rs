//! BVH motion capture: parser and forward kinematics.
