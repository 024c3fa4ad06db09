//! Pose-diversity selection and mirroring on the embedded default clips and character.

use std::sync::Arc;

use dihgen_synth::bvh::Bvh;
use dihgen_synth::pose_select::{self, DEFAULT_THRESHOLD_M};
use dihgen_synth::retarget::Retarget;
use dihgen_synth::skin::joint_positions;

#[test]
fn a_clip_that_repeats_itself_loses_its_duplicates() {
    let character = dihgen_synth::assets::characters(&[]).unwrap().remove(0);
    let skel = &character.skeleton;
    let mut report = Vec::new();
    let mut most = 0;
    let (mut kept, mut frames) = (0, 0);
    // Every 25th clip of the library: all its families, in a few seconds.
    for clip in dihgen_synth::assets::clips(&[])
        .unwrap()
        .into_iter()
        .step_by(25)
    {
        let select = |rt: &Retarget| {
            pose_select::select_library(&[rt], skel, DEFAULT_THRESHOLD_M, 1)
                .unwrap()
                .remove(0)
        };
        let single = select(&Retarget::new_shared(Arc::clone(&clip.bvh), skel).unwrap());
        // The same motion twice in a row.
        let b: &Bvh = &clip.bvh;
        let mut twice = b.clone();
        twice.motion.extend_from_slice(&b.motion);
        twice.num_frames *= 2;
        let sel = select(&Retarget::new(&twice, skel).unwrap());
        let n = b.num_frames as u32;
        assert!(
            sel.iter().all(|&f| f < n),
            "{}: frames of the repeat kept: {sel:?}",
            clip.id
        );
        assert_eq!(sel, single, "{}", clip.id);
        assert!(sel.len() < b.num_frames, "{}", clip.id);
        (kept, frames) = (kept + sel.len(), frames + b.num_frames);
        most = most.max(sel.len());
        report.push(format!("{}: {} of {n} frames", clip.id, single.len()));
    }
    eprintln!("distinct poses per clip: {}", report.join("; "));
    // Motion at 30 fps is redundant: far fewer poses than frames.
    assert!(
        kept * 2 < frames,
        "{kept} distinct poses in {frames} frames"
    );
    assert!(most > 5, "no clip has varied poses: {report:?}");
}

#[test]
fn mirroring_swaps_sides_and_is_an_involution() {
    let character = dihgen_synth::assets::characters(&[]).unwrap().remove(0);
    let skel = &character.skeleton;
    let clip = dihgen_synth::assets::clips(&[]).unwrap().remove(0);
    let rt = Retarget::new_shared(Arc::clone(&clip.bvh), skel).unwrap();
    let pose = rt.pose(rt.num_frames() / 3);
    let m = pose_select::mirror_pose(skel, &pose);
    let back = pose_select::mirror_pose(skel, &m);
    let (p, pm, pb) = (
        joint_positions(&pose),
        joint_positions(&m),
        joint_positions(&back),
    );
    let idx = |n: &str| character.joint_index(n).unwrap();
    let reflect = |v: glam::Vec3| glam::Vec3::new(-v.x, v.y, v.z);
    for (l, r) in [
        ("LeftHand", "RightHand"),
        ("LeftFoot", "RightFoot"),
        ("Head", "Head"),
    ] {
        assert!(pm[idx(l)].distance(reflect(p[idx(r)])) < 1e-5, "{l}");
    }
    for (a, b) in p.iter().zip(&pb) {
        assert!(a.distance(*b) < 1e-4);
    }
    for w in &m.joint_world {
        assert!(
            glam::Mat3::from_mat4(*w).determinant() > 0.0,
            "mirrored joint is a reflection"
        );
    }
}
