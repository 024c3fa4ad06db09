//! The 17 DIH keypoints, their 16 limbs, and keypoint labelling with visibility.

/// Keypoint names in the order of the authors' released code.
pub const KEYPOINTS: [&str; 17] = [
    "Neck",
    "Head",
    "HeadTop",
    "LeftHip",
    "LeftKnee",
    "LeftAnkle",
    "LeftShoulder",
    "LeftElbow",
    "LeftWrist",
    "RightHip",
    "RightKnee",
    "RightAnkle",
    "RightShoulder",
    "RightElbow",
    "RightWrist",
    "LeftEye",
    "RightEye",
];

/// The 16 limbs (pairs of keypoint indices) used for part affinity fields.
pub const LIMBS: [(usize, usize); 16] = [
    (0, 1),
    (1, 2),
    (0, 3),
    (3, 4),
    (4, 5),
    (0, 6),
    (6, 7),
    (7, 8),
    (0, 9),
    (9, 10),
    (10, 11),
    (0, 12),
    (12, 13),
    (13, 14),
    (1, 15),
    (1, 16),
];
