//! BVH text of a clip in the cgspeed layout: tabs, CMU units, numbers with no more decimals
//! than they carry (trailing zeros dropped).

use std::fmt::Write as _;

use glam::DVec3;

use super::skeleton::{Bone, CMU_UNIT_M};

/// `x` with at most `decimals` decimals, trailing zeros (and a bare point) dropped; "0" for
/// anything that rounds to zero.
pub(crate) fn push_num(out: &mut String, x: f64, decimals: usize) {
    let s = format!("{x:.decimals$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s.as_str()
    };
    if s == "-0" || s.is_empty() {
        out.push('0');
    } else {
        out.push_str(s);
    }
}

fn push_vec(out: &mut String, m: DVec3) {
    let u = m / CMU_UNIT_M;
    for (i, c) in u.to_array().into_iter().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        push_num(out, c, 5);
    }
}

/// The whole file: hierarchy of `sk`, then one line of channel values per frame.
pub(crate) fn write(sk: &[Bone], frame_time: f64, frames: &[Vec<f64>]) -> String {
    let mut out = String::with_capacity(4096 + frames.len() * 560);
    out.push_str("HIERARCHY\n");
    fn emit(sk: &[Bone], j: usize, depth: usize, out: &mut String) {
        let ind = "\t".repeat(depth);
        let bone = &sk[j];
        let kind = if bone.parent.is_none() {
            "ROOT"
        } else {
            "JOINT"
        };
        let _ = writeln!(out, "{ind}{kind} {}", bone.name);
        let _ = writeln!(out, "{ind}{{");
        let _ = write!(out, "{ind}\tOFFSET ");
        push_vec(out, bone.offset);
        out.push('\n');
        if bone.parent.is_none() {
            let _ = writeln!(
                out,
                "{ind}\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
            );
        } else {
            let _ = writeln!(out, "{ind}\tCHANNELS 3 Zrotation Yrotation Xrotation");
        }
        for c in (0..sk.len()).filter(|&c| sk[c].parent == Some(j)) {
            emit(sk, c, depth + 1, out);
        }
        if let Some(e) = bone.end {
            let _ = writeln!(out, "{ind}\tEnd Site");
            let _ = writeln!(out, "{ind}\t{{");
            let _ = write!(out, "{ind}\t\tOFFSET ");
            push_vec(out, e);
            out.push('\n');
            let _ = writeln!(out, "{ind}\t}}");
        }
        let _ = writeln!(out, "{ind}}}");
    }
    emit(sk, 0, 0, &mut out);
    out.push_str("MOTION\n");
    let _ = writeln!(out, "Frames: {}", frames.len());
    let _ = writeln!(out, "Frame Time: {:.7}", frame_time);
    for f in frames {
        for (i, &x) in f.iter().enumerate() {
            if i > 0 {
                out.push(' ');
            }
            push_num(&mut out, x, 3);
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_written_short() {
        let mut s = String::new();
        for (x, d) in [(1.5, 3), (-0.0001, 3), (2.0, 3), (-12.3456, 2), (0.1, 5)] {
            push_num(&mut s, x, d);
            s.push(' ');
        }
        assert_eq!(s, "1.5 0 2 -12.35 0.1 ");
    }
}
