//! Pose diversity: motion is highly redundant frame to frame and clip to clip, so frames are
//! selected greedily over a whole library, keeping a frame only when its root-aligned pose
//! differs from every pose kept before it by at least a threshold (mean per-joint distance,
//! meters); plus left/right mirroring as an augmentation.
//!
//! Root alignment removes the hips' position and heading (the yaw of the right-to-left hip
//! vector), so a walk that covers ground or turns in place still repeats its poses.

use anyhow::{bail, Context, Result};
use glam::{Mat3, Mat4, Quat, Vec3};

use rayon::prelude::*;

use crate::assets::Clip;
use crate::character::{Character, Pose, Skeleton};
use crate::config::PoseConfig;
use crate::retarget::{Matching, Retarget};

/// Default selection threshold: 3 cm mean per-joint distance.
pub const DEFAULT_THRESHOLD_M: f32 = 0.03;

/// Joint positions with the hips at the origin and the hips' heading turned to +X (the
/// right-to-left hip vector's horizontal direction).
pub(crate) fn root_aligned(
    positions: &[Vec3],
    hips: usize,
    left_hip: usize,
    right_hip: usize,
) -> Vec<Vec3> {
    let root = positions[hips];
    let across = positions[left_hip] - positions[right_hip];
    let yaw = across.z.atan2(across.x);
    let undo = Quat::from_rotation_y(yaw);
    positions.iter().map(|p| undo * (*p - root)).collect()
}

/// Root-aligned joint positions of frame `frame` of a retargeted clip, flattened `[x, y, z]`
/// per joint.
fn aligned_frame(rt: &Retarget, frame: usize, hips: [usize; 3]) -> Vec<f32> {
    let p = crate::skin::joint_positions(&rt.pose(frame));
    root_aligned(&p, hips[0], hips[1], hips[2])
        .into_iter()
        .flat_map(|v| v.to_array())
        .collect()
}

/// Whether the mean per-joint distance of two flattened poses is below `threshold`, stopping
/// as soon as the sum passes it.
fn closer_than(a: &[f32], b: &[f32], threshold: f32) -> bool {
    let limit = threshold * (a.len() / 3) as f32;
    let mut sum = 0.0f32;
    for (x, y) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
        let d = [x[0] - y[0], x[1] - y[1], x[2] - y[2]];
        sum += (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if sum >= limit {
            return false;
        }
    }
    true
}

/// Greedy selection: the indices of `poses` (flattened, in order) that are at least `threshold`
/// (mean per-joint distance) from every pose of `kept` and from those taken before them, which
/// are appended to `kept`.
fn keep_novel(kept: &mut Vec<Vec<f32>>, poses: Vec<Vec<f32>>, threshold: f32) -> Vec<usize> {
    let mut out = Vec::new();
    for (i, pose) in poses.into_iter().enumerate() {
        if !kept.par_iter().any(|k| closer_than(k, &pose, threshold)) {
            kept.push(pose);
            out.push(i);
        }
    }
    out
}

/// The hips and hip joints of a skeleton, for root alignment.
fn hip_joints(skeleton: &Skeleton) -> Result<[usize; 3]> {
    let find = |n: &str| {
        skeleton
            .joints
            .iter()
            .position(|j| j.name == n)
            .ok_or_else(|| anyhow::anyhow!("pose selection needs joint '{n}' in the skeleton"))
    };
    Ok([find("Hips")?, find("LeftUpLeg")?, find("RightUpLeg")?])
}

/// Distinct frames of a whole library, counted once: one greedy pass over every `stride`-th
/// frame of every clip in order (clips as given, each retargeted onto the same reference
/// `skeleton`), keeping a frame only when its root-aligned pose is at least `threshold` (mean
/// per-joint distance, meters) from every frame kept before it in any clip. Near-copies in
/// different clips therefore count once. Returns the kept frames of each clip, increasing.
pub fn select_library(
    clips: &[&Retarget],
    skeleton: &Skeleton,
    threshold: f32,
    stride: usize,
) -> Result<Vec<Vec<u32>>> {
    if stride == 0 {
        bail!("pose selection stride must be at least 1");
    }
    let hips = hip_joints(skeleton)?;
    let mut kept: Vec<Vec<f32>> = Vec::new();
    let mut out = Vec::with_capacity(clips.len());
    for rt in clips {
        let poses: Vec<Vec<f32>> = (0..rt.num_frames())
            .into_par_iter()
            .step_by(stride)
            .map(|f| aligned_frame(rt, f, hips))
            .collect();
        let kept_now = keep_novel(&mut kept, poses, threshold);
        out.push(kept_now.into_iter().map(|i| (i * stride) as u32).collect());
    }
    Ok(out)
}

/// Distinct frames of every clip, selected library-wide on the reference character's skeleton
/// ([`select_library`] over the clips in id order), and the frames looked at per
/// clip. Taken from the clips' sidecars when every clip carries a selection made on the same
/// reference with the same threshold and stride 1 (the embedded library does), else computed
/// here; `threshold = 0` keeps every `stride`-th frame.
pub fn library_frames(
    clips: &[Clip],
    reference: &Character,
    matchings: &[Matching],
    cfg: &PoseConfig,
) -> Result<(Vec<Vec<u32>>, Vec<u64>)> {
    let stride = cfg.stride.max(1);
    let candidates = clips
        .iter()
        .map(|c| c.bvh.num_frames.div_ceil(stride) as u64)
        .collect();
    if cfg.threshold <= 0.0 {
        let all = clips
            .iter()
            .map(|c| {
                (0..c.bvh.num_frames)
                    .step_by(stride)
                    .map(|f| f as u32)
                    .collect()
            })
            .collect();
        return Ok((all, candidates));
    }
    let stored: Option<Vec<Vec<u32>>> = clips
        .iter()
        .map(|c| {
            c.meta
                .distinct
                .as_ref()
                .filter(|d| {
                    d.reference == reference.id && d.threshold_m == cfg.threshold && stride == 1
                })
                .map(|d| d.frames.clone())
        })
        .collect();
    if let Some(frames) = stored {
        for (c, f) in clips.iter().zip(&frames) {
            anyhow::ensure!(
                f.iter().all(|&f| (f as usize) < c.bvh.num_frames),
                "clip {}: its sidecar names distinct frames beyond its {} frames",
                c.id,
                c.bvh.num_frames
            );
        }
        return Ok((frames, candidates));
    }
    let retargets: Vec<Retarget> = clips
        .par_iter()
        .zip(matchings)
        .map(|(c, m)| Retarget::from_matching(c.bvh.clone(), &reference.skeleton, m))
        .collect();
    let mut order: Vec<usize> = (0..clips.len()).collect();
    order.sort_by(|&a, &b| clips[a].id.cmp(&clips[b].id));
    let ordered: Vec<&Retarget> = order.iter().map(|&i| &retargets[i]).collect();
    let selected = select_library(&ordered, &reference.skeleton, cfg.threshold, stride)
        .context("selecting the distinct poses of the clips")?;
    let mut frames = vec![Vec::new(); clips.len()];
    for (i, f) in order.into_iter().zip(selected) {
        frames[i] = f;
    }
    Ok((frames, candidates))
}

/// The left/right partner of a joint name (`Left…`↔`Right…`, `L…`↔`R…` before an upper-case
/// letter), if the skeleton has it; otherwise the joint itself.
fn partner(skeleton: &Skeleton, j: usize) -> usize {
    let name = &skeleton.joints[j].name;
    let swapped = if let Some(rest) = name.strip_prefix("Left") {
        Some(format!("Right{rest}"))
    } else if let Some(rest) = name.strip_prefix("Right") {
        Some(format!("Left{rest}"))
    } else {
        let b = name.as_bytes();
        if b.len() > 1 && b[1].is_ascii_uppercase() && (b[0] == b'L' || b[0] == b'R') {
            let other = if b[0] == b'L' { "R" } else { "L" };
            Some(format!("{other}{}", &name[1..]))
        } else {
            None
        }
    };
    swapped
        .and_then(|s| skeleton.joints.iter().position(|x| x.name == s))
        .unwrap_or(j)
}

/// The mirror image of a pose through the x = 0 plane (the character's sagittal plane), with
/// left and right joints swapped: the left arm does what the right arm did. Exact for
/// left/right-symmetric characters (MakeHuman's are); every joint keeps a proper rotation.
pub fn mirror_pose(skeleton: &Skeleton, pose: &Pose) -> Pose {
    let m = Mat3::from_diagonal(Vec3::new(-1.0, 1.0, 1.0));
    let linear = |x: &Mat4| Mat3::from_mat4(*x);
    let joint_world = (0..skeleton.joints.len())
        .map(|j| {
            let s = partner(skeleton, j);
            // World rotation change of the partner: posed = Q * bind (linear parts).
            let q = linear(&pose.joint_world[s]) * linear(&skeleton.joints[s].bind_world).inverse();
            let q_mirrored = m * q * m;
            let lin = q_mirrored * linear(&skeleton.joints[j].bind_world);
            let t = m * pose.joint_world[s].w_axis.truncate();
            let mut out = Mat4::from_mat3(lin);
            out.w_axis = t.extend(1.0);
            out
        })
        .collect();
    Pose { joint_world }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn greedy_selection_drops_repeats_and_near_duplicates() {
        let pose = |x: f32| vec![x, 0.0, 0.0, 0.0, 1.0, x];
        let poses: Vec<Vec<f32>> = [0.0, 0.01, 0.1, 0.0, 0.1, 0.2].map(pose).into();
        assert_eq!(keep_novel(&mut Vec::new(), poses.clone(), 0.05), [0, 2, 5]);
        assert_eq!(
            keep_novel(&mut Vec::new(), poses.clone(), 0.0),
            [0, 1, 2, 3, 4, 5]
        );
        // Poses kept earlier (another clip's) count: near-copies of them are dropped.
        let mut kept = vec![pose(0.1)];
        assert_eq!(keep_novel(&mut kept, poses, 0.05), [0, 5]);
        assert_eq!(kept.len(), 3);
    }

    #[test]
    fn root_alignment_removes_position_and_heading() {
        let p = vec![
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.1, 0.9, 0.0),
            Vec3::new(-0.1, 0.9, 0.0),
            Vec3::new(0.0, 1.5, 0.1),
        ];
        let turn = Quat::from_rotation_y(0.7);
        let q: Vec<Vec3> = p
            .iter()
            .map(|x| turn * *x + Vec3::new(3.0, 0.0, -2.0))
            .collect();
        let (a, b) = (root_aligned(&p, 0, 1, 2), root_aligned(&q, 0, 1, 2));
        assert!(a.iter().zip(&b).all(|(x, y)| x.distance(*y) < 1e-5));
        assert!(a[1].z.abs() < 1e-6 && a[1].x > 0.0);
    }
}
