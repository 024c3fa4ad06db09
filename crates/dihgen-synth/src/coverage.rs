//! Coverage of real motion by a motion library (`dihgen mocap coverage`): for every frame of
//! reference clips (real motion capture), the distance to the nearest pose the library gives a
//! render run.
//!
//! Both the reference frames and the library's distinct poses (and their mirror images when
//! `poses.mirror_probability` is above 0, as render then draws them) are retargeted onto the reference character's skeleton; a
//! pose is its 13 skeleton keypoints (Neck, shoulders, elbows, wrists, hips, knees, ankles: not
//! Head, HeadTop and the eyes, which depend on where a character's head anchors sit), with the
//! mid-hip moved to the origin and the hips' heading (the right-to-left hip vector's horizontal
//! direction) turned to +X. The distance of two poses is the mean per-keypoint position error.

use rayon::prelude::*;

use anyhow::{Context, Result};
use glam::{Quat, Vec3};

use crate::assets::Clip;
use crate::character::Character;
use crate::config::PoseConfig;
use crate::pose_select::{library_frames, mirror_pose};
use crate::retarget::{JointMap, Matching, Retarget};
use crate::rig::KeypointRig;

/// The keypoints compared (indices into `dihgen_types::label::KEYPOINTS`): all but Head,
/// HeadTop and the eyes.
pub const COMPARED: [usize; 13] = [0, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14];

/// How near a library comes to one reference clip: per frame, the mean per-keypoint distance
/// to the nearest library pose, meters.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipCoverage {
    pub clip: String,
    pub distances: Vec<f32>,
    /// Per compared keypoint (in [`COMPARED`] order), its mean distance to the same keypoint
    /// of the nearest library pose over the clip's frames, meters: which joints the library
    /// covers least.
    pub per_keypoint: [f32; 13],
}

/// A library's coverage of reference clips.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    /// Library poses compared against (distinct poses, and their mirror images when counted).
    pub poses: usize,
    pub clips: Vec<ClipCoverage>,
}

impl ClipCoverage {
    /// The `q`-quantile (0..=1, nearest rank) of the distances.
    pub fn quantile(&self, q: f64) -> f32 {
        let mut d = self.distances.clone();
        d.sort_by(f32::total_cmp);
        let i = ((d.len() as f64 - 1.0) * q).round() as usize;
        d.get(i).copied().unwrap_or(f32::NAN)
    }
}

/// A pose as coverage compares it: the 13 keypoints, mid-hip at the origin, heading along +X,
/// flattened.
fn aligned(world: &[Vec3; 17]) -> [f32; 39] {
    let (l, r) = (world[3], world[9]);
    let mid = (l + r) * 0.5;
    let across = l - r;
    let undo = Quat::from_rotation_y(across.z.atan2(across.x));
    let mut out = [0.0; 39];
    for (o, &k) in out.chunks_exact_mut(3).zip(&COMPARED) {
        o.copy_from_slice(&(undo * (world[k] - mid)).to_array());
    }
    out
}

fn keypoint_distances(a: &[f32; 39], b: &[f32; 39]) -> [f32; 13] {
    let mut out = [0.0; 13];
    for ((o, x), y) in out.iter_mut().zip(a.chunks_exact(3)).zip(b.chunks_exact(3)) {
        let d = [x[0] - y[0], x[1] - y[1], x[2] - y[2]];
        *o = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    }
    out
}

fn distance(a: &[f32; 39], b: &[f32; 39]) -> f32 {
    keypoint_distances(a, b).iter().sum::<f32>() / COMPARED.len() as f32
}

/// The coverage of each reference clip (every frame) by `library` (its distinct poses by
/// `poses`, as a render run selects them, with their mirror images when render mirrors), on
/// the skeleton of `reference`; `map` names the reference clips' joints.
pub fn coverage(
    library: &[Clip],
    references: &[Clip],
    reference: &Character,
    poses: &PoseConfig,
    map: Option<&JointMap>,
) -> Result<Coverage> {
    let rig = KeypointRig::new(reference)?;
    let skeleton = &reference.skeleton;
    let matchings = library
        .iter()
        .map(|c| {
            Matching::new(&c.bvh, skeleton, None)
                .with_context(|| format!("library clip '{}' onto '{}'", c.id, reference.id))
        })
        .collect::<Result<Vec<_>>>()?;
    let (frames, _) = library_frames(library, reference, &matchings, poses)?;
    let mirrors = poses.mirror_probability > 0.0;
    let pool: Vec<[f32; 39]> = library
        .par_iter()
        .zip(&matchings)
        .zip(&frames)
        .flat_map_iter(|((c, m), frames)| {
            let rt = Retarget::from_matching(c.bvh.clone(), skeleton, m);
            let rig = &rig;
            frames.iter().flat_map(move |&f| {
                let pose = rt.pose(f as usize);
                let mut out = vec![aligned(&rig.world_positions(&pose))];
                if mirrors {
                    out.push(aligned(&rig.world_positions(&mirror_pose(skeleton, &pose))));
                }
                out
            })
        })
        .collect();
    anyhow::ensure!(!pool.is_empty(), "the library has no poses");
    let clips = references
        .iter()
        .map(|c| {
            let m = Matching::new(&c.bvh, skeleton, map)
                .with_context(|| format!("reference clip '{}' onto '{}'", c.id, reference.id))?;
            let rt = Retarget::from_matching(c.bvh.clone(), skeleton, &m);
            let nearest: Vec<(f32, [f32; 13])> = (0..rt.num_frames())
                .into_par_iter()
                .map(|f| {
                    let p = aligned(&rig.world_positions(&rt.pose(f)));
                    let (d, q) = pool
                        .iter()
                        .map(|q| (distance(&p, q), q))
                        .min_by(|a, b| a.0.total_cmp(&b.0))
                        .expect("the pool is not empty");
                    (d, keypoint_distances(&p, q))
                })
                .collect();
            let mut per_keypoint = [0.0; 13];
            for (_, k) in &nearest {
                for (sum, d) in per_keypoint.iter_mut().zip(k) {
                    *sum += d / nearest.len().max(1) as f32;
                }
            }
            Ok(ClipCoverage {
                clip: c.id.clone(),
                distances: nearest.iter().map(|n| n.0).collect(),
                per_keypoint,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Coverage {
        poses: pool.len(),
        clips,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_removes_the_hips_position_and_heading() {
        let mut a = [Vec3::ZERO; 17];
        for (k, p) in a.iter_mut().enumerate() {
            *p = Vec3::new(k as f32 * 0.1, 1.0 + (k % 3) as f32 * 0.2, 0.05 * k as f32);
        }
        a[3] = Vec3::new(0.1, 0.9, 0.0);
        a[9] = Vec3::new(-0.1, 0.9, 0.0);
        let turn = Quat::from_rotation_y(1.1);
        let moved = a.map(|p| turn * p + Vec3::new(3.0, 0.0, -2.0));
        let (x, y) = (aligned(&a), aligned(&moved));
        assert!(distance(&x, &y) < 1e-5);
        let mut raised = a;
        raised[8] += Vec3::new(0.0, 0.13, 0.0);
        assert!((distance(&x, &aligned(&raised)) - 0.01).abs() < 1e-5);
        let c = ClipCoverage {
            clip: "x".into(),
            distances: vec![0.4, 0.1, 0.3, 0.2, 0.5],
            per_keypoint: [0.0; 13],
        };
        assert_eq!(
            (c.quantile(0.5), c.quantile(0.9), c.quantile(1.0)),
            (0.3, 0.5, 0.5)
        );
    }
}
