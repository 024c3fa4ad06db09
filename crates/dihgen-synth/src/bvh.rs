//! BVH motion capture: parser and forward kinematics.
//!
//! A BVH file has a `HIERARCHY` section (joints with an `OFFSET` from their parent, a list of
//! `CHANNELS` and optional `End Site`s) and a `MOTION` section (one line of channel values per
//! frame). Rotation channels are in degrees and compose in the order they are listed: for
//! `Zrotation Yrotation Xrotation` the local transform is `T(offset + translation) * Rz * Ry * Rx`.
//! Lengths stay in the file's units.
//!
//! Values that parse but describe no body are refused with the file, the line and the joint or
//! channel: at most [`MAX_JOINTS`] joints nested at most [`MAX_DEPTH`] deep, offsets and
//! position channels within [`MAX_LENGTH`] units of zero (100 m in millimetre files), rotations
//! within [`MAX_ROTATION_DEG`], and a frame time of [`FRAME_TIME_S`].

use std::path::Path;

use anyhow::{bail, Context, Result};
use glam::{Mat4, Quat, Vec3};

/// Most joints a skeleton may have (the CMU skeletons have 31, a hand-detailed one ~150).
pub const MAX_JOINTS: usize = 512;
/// Deepest joint nesting (a human skeleton is about 10 deep, with fingers about 15).
pub const MAX_DEPTH: usize = 64;
/// Largest magnitude of an offset or position value, file units: 100 m in millimetres.
pub const MAX_LENGTH: f32 = 1e5;
/// Largest magnitude of a rotation value, degrees (unwrapped angles may exceed 360°).
pub const MAX_ROTATION_DEG: f32 = 1e5;
/// Accepted seconds per frame: 1,000 down to 1 frame per second.
pub const FRAME_TIME_S: [f64; 2] = [1e-3, 1.0];

/// One animated degree of freedom of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    Xposition,
    Yposition,
    Zposition,
    Xrotation,
    Yrotation,
    Zrotation,
}

impl Channel {
    /// Parses a channel name as written in BVH files (case-insensitive).
    pub(crate) fn from_name(name: &str) -> Option<Channel> {
        const NAMES: [(&str, Channel); 6] = [
            ("Xposition", Channel::Xposition),
            ("Yposition", Channel::Yposition),
            ("Zposition", Channel::Zposition),
            ("Xrotation", Channel::Xrotation),
            ("Yrotation", Channel::Yrotation),
            ("Zrotation", Channel::Zrotation),
        ];
        NAMES
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name))
            .map(|&(_, c)| c)
    }
}

/// One joint of a BVH hierarchy.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    pub name: String,
    /// Index of the parent joint; parents come before their children.
    pub parent: Option<usize>,
    /// Position of the joint in its parent's frame in the zero pose.
    pub offset: Vec3,
    /// Animated channels, in file order.
    pub channels: Vec<Channel>,
    /// Index of this joint's first channel within a frame row.
    pub channel_start: usize,
    /// Offset of the `End Site` (the tip of a leaf segment), if the joint has one.
    pub end_site: Option<Vec3>,
}

/// A parsed BVH clip.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    /// Joints in file order (depth first, parents before children).
    pub joints: Vec<BvhJoint>,
    /// Seconds per frame.
    pub frame_time: f64,
    pub num_frames: usize,
    /// Channel values per frame (the row length).
    pub num_channels: usize,
    /// Motion data, row-major: `num_frames` rows of `num_channels` values.
    pub motion: Vec<f32>,
    /// What was read but is not quite right (one frame line more than `Frames:` declares),
    /// for the caller to show.
    pub warnings: Vec<String>,
}

/// A whitespace-separated word of the hierarchy section with its 1-based line number.
struct Tok<'a> {
    text: &'a str,
    line: usize,
}

struct Toks<'a> {
    toks: std::vec::IntoIter<Tok<'a>>,
    src: &'a str,
    /// Line reported when the hierarchy ends unexpectedly.
    end_line: usize,
}

impl<'a> Toks<'a> {
    fn next(&mut self) -> Option<Tok<'a>> {
        self.toks.next()
    }

    /// The next token, or an error that names what was expected.
    fn expect(&mut self, what: &str) -> Result<Tok<'a>> {
        match self.toks.next() {
            Some(t) => Ok(t),
            None => bail!(
                "{}:{}: unexpected end of the hierarchy, expected {what}",
                self.src,
                self.end_line
            ),
        }
    }

    fn expect_word(&mut self, word: &str) -> Result<Tok<'a>> {
        let t = self.expect(&format!("'{word}'"))?;
        if t.text != word {
            bail!(
                "{}:{}: expected '{word}', found '{}'",
                self.src,
                t.line,
                t.text
            );
        }
        Ok(t)
    }

    /// Three numbers, each within [`MAX_LENGTH`] of zero (an offset).
    fn vec3(&mut self, what: &str) -> Result<Vec3> {
        let mut v = [0.0f32; 3];
        for x in &mut v {
            let t = self.expect(what)?;
            *x = parse_f32(t.text).with_context(|| {
                format!(
                    "{}:{}: {what}: '{}' is not a number",
                    self.src, t.line, t.text
                )
            })?;
            if x.abs() > MAX_LENGTH {
                bail!(
                    "{}:{}: {what} {} is farther than {MAX_LENGTH} units from zero (100 m in \
                     millimetres): no body is that large",
                    self.src,
                    t.line,
                    t.text
                );
            }
        }
        Ok(Vec3::from_array(v))
    }
}

fn parse_f32(s: &str) -> Result<f32> {
    let v: f32 = s.parse()?;
    if !v.is_finite() {
        bail!("not finite");
    }
    Ok(v)
}

impl Bvh {
    /// Reads and parses a BVH file.
    pub fn load(path: impl AsRef<Path>) -> Result<Bvh> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading BVH file {}", path.display()))?;
        Bvh::parse(&text, &path.display().to_string())
    }

    /// Parses BVH text; `source` names the input in error messages (`file:line: problem`).
    pub fn parse(text: &str, source: &str) -> Result<Bvh> {
        let lines: Vec<&str> = text.lines().collect();
        let motion_at = lines
            .iter()
            .position(|l| l.split_whitespace().next() == Some("MOTION"));
        let hier_end = motion_at.unwrap_or(lines.len());
        let mut toks = Vec::new();
        for (i, l) in lines[..hier_end].iter().enumerate() {
            toks.extend(l.split_whitespace().map(|text| Tok { text, line: i + 1 }));
        }
        let mut toks = Toks {
            toks: toks.into_iter(),
            src: source,
            end_line: hier_end.max(1),
        };
        let joints = parse_hierarchy(&mut toks)?;
        let Some(motion_at) = motion_at else {
            bail!(
                "{source}:{}: file ends without a MOTION section",
                lines.len().max(1)
            );
        };
        let num_channels = joints.iter().map(|j| j.channels.len()).sum();
        let mut channels = vec![("", Channel::Xposition); num_channels];
        for j in &joints {
            for (k, &c) in j.channels.iter().enumerate() {
                channels[j.channel_start + k] = (j.name.as_str(), c);
            }
        }
        let (num_frames, frame_time, motion, warnings) =
            parse_motion(&lines, motion_at + 1, &channels, source)?;
        Ok(Bvh {
            joints,
            frame_time,
            num_frames,
            num_channels,
            motion,
            warnings,
        })
    }

    /// Channel values of frame `i` (panics if `i >= num_frames`).
    pub fn frame(&self, i: usize) -> &[f32] {
        &self.motion[i * self.num_channels..(i + 1) * self.num_channels]
    }

    /// Index of the joint called `name` (exact match).
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Local rotation and translation (offset plus position channels) of joint `j` in `frame`.
    pub(crate) fn local_rt(&self, frame: usize, j: usize) -> (Quat, Vec3) {
        let joint = &self.joints[j];
        let row =
            &self.frame(frame)[joint.channel_start..joint.channel_start + joint.channels.len()];
        let mut q = Quat::IDENTITY;
        let mut t = joint.offset;
        for (&c, &v) in joint.channels.iter().zip(row) {
            match c {
                Channel::Xposition => t.x += v,
                Channel::Yposition => t.y += v,
                Channel::Zposition => t.z += v,
                Channel::Xrotation => q *= Quat::from_rotation_x(v.to_radians()),
                Channel::Yrotation => q *= Quat::from_rotation_y(v.to_radians()),
                Channel::Zrotation => q *= Quat::from_rotation_z(v.to_radians()),
            }
        }
        (q.normalize(), t)
    }

    /// Joint-to-parent transforms of every joint in `frame`.
    pub fn local_transforms(&self, frame: usize) -> Vec<Mat4> {
        (0..self.joints.len())
            .map(|j| {
                let (q, t) = self.local_rt(frame, j);
                Mat4::from_rotation_translation(q, t)
            })
            .collect()
    }

    /// Joint-to-world transforms of every joint in `frame` (forward kinematics, file units).
    pub fn world_transforms(&self, frame: usize) -> Vec<Mat4> {
        let (rot, pos) = self.world_rt(frame);
        rot.iter()
            .zip(&pos)
            .map(|(&q, &p)| Mat4::from_rotation_translation(q, p))
            .collect()
    }

    /// Forward kinematics as world rotations and world positions of every joint in `frame`.
    pub fn world_rt(&self, frame: usize) -> (Vec<Quat>, Vec<Vec3>) {
        let n = self.joints.len();
        let mut rot = Vec::with_capacity(n);
        let mut pos = Vec::with_capacity(n);
        for (j, joint) in self.joints.iter().enumerate() {
            let (q, t) = self.local_rt(frame, j);
            match joint.parent {
                Some(p) => {
                    let (pq, pp): (Quat, Vec3) = (rot[p], pos[p]);
                    pos.push(pp + pq * t);
                    rot.push((pq * q).normalize());
                }
                None => {
                    pos.push(t);
                    rot.push(q);
                }
            }
        }
        (rot, pos)
    }

    /// World positions of the joints in the zero pose (all channels zero): summed offsets.
    pub fn rest_positions(&self) -> Vec<Vec3> {
        let mut pos: Vec<Vec3> = Vec::with_capacity(self.joints.len());
        for joint in &self.joints {
            let base = joint.parent.map_or(Vec3::ZERO, |p| pos[p]);
            pos.push(base + joint.offset);
        }
        pos
    }
}

/// Builder state of a joint whose `{` is open.
struct Open {
    joint: usize,
    line: usize,
    has_offset: bool,
}

fn parse_hierarchy(toks: &mut Toks) -> Result<Vec<BvhJoint>> {
    let src = toks.src;
    let first = toks.expect("'HIERARCHY'")?;
    if first.text != "HIERARCHY" {
        bail!(
            "{src}:{}: expected 'HIERARCHY', found '{}'",
            first.line,
            first.text
        );
    }
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut stack: Vec<Open> = Vec::new();
    let mut next_channel = 0usize;
    loop {
        let Some(t) = toks.next() else {
            if let Some(open) = stack.last() {
                bail!(
                    "{src}:{}: hierarchy ends inside joint '{}' opened at line {}: missing '}}'",
                    toks.end_line,
                    joints[open.joint].name,
                    open.line
                );
            }
            break;
        };
        if stack.is_empty() {
            if t.text == "ROOT" {
                open_joint(toks, &mut joints, &mut stack, None, t.line)?;
                continue;
            }
            bail!(
                "{src}:{}: expected 'ROOT' or 'MOTION', found '{}'",
                t.line,
                t.text
            );
        }
        let top = stack.last_mut().expect("stack is not empty");
        let j = top.joint;
        match t.text {
            "JOINT" => open_joint(toks, &mut joints, &mut stack, Some(j), t.line)?,
            "OFFSET" => {
                if top.has_offset {
                    bail!(
                        "{src}:{}: joint '{}' has a second OFFSET",
                        t.line,
                        joints[j].name
                    );
                }
                top.has_offset = true;
                joints[j].offset = toks.vec3("OFFSET value")?;
            }
            "CHANNELS" => {
                if !joints[j].channels.is_empty() {
                    bail!(
                        "{src}:{}: joint '{}' has a second CHANNELS line",
                        t.line,
                        joints[j].name
                    );
                }
                let nt = toks.expect("the channel count")?;
                let n: usize = nt.text.parse().map_err(|_| {
                    anyhow::anyhow!(
                        "{src}:{}: channel count '{}' is not a non-negative integer",
                        nt.line,
                        nt.text
                    )
                })?;
                if n > 6 {
                    bail!(
                        "{src}:{}: joint '{}' declares {n} channels (at most 6)",
                        nt.line,
                        joints[j].name
                    );
                }
                let mut channels = Vec::with_capacity(n);
                for _ in 0..n {
                    let ct = toks.expect("a channel name")?;
                    let Some(c) = Channel::from_name(ct.text) else {
                        bail!(
                            "{src}:{}: unknown channel '{}' in joint '{}'",
                            ct.line,
                            ct.text,
                            joints[j].name
                        );
                    };
                    if channels.contains(&c) {
                        bail!(
                            "{src}:{}: channel '{}' repeated in joint '{}'",
                            ct.line,
                            ct.text,
                            joints[j].name
                        );
                    }
                    channels.push(c);
                }
                joints[j].channel_start = next_channel;
                next_channel += n;
                joints[j].channels = channels;
            }
            "End" => {
                toks.expect_word("Site")?;
                toks.expect_word("{")?;
                toks.expect_word("OFFSET")?;
                let v = toks.vec3("End Site OFFSET value")?;
                toks.expect_word("}")?;
                if joints[j].end_site.is_some() {
                    bail!(
                        "{src}:{}: joint '{}' has a second End Site",
                        t.line,
                        joints[j].name
                    );
                }
                joints[j].end_site = Some(v);
            }
            "}" => {
                if !top.has_offset {
                    bail!(
                        "{src}:{}: joint '{}' (line {}) has no OFFSET",
                        t.line,
                        joints[j].name,
                        top.line
                    );
                }
                stack.pop();
            }
            other => bail!(
                "{src}:{}: unexpected '{other}' in joint '{}'",
                t.line,
                joints[j].name
            ),
        }
    }
    if joints.is_empty() {
        bail!("{src}:{}: the hierarchy has no ROOT joint", toks.end_line);
    }
    Ok(joints)
}

fn open_joint(
    toks: &mut Toks,
    joints: &mut Vec<BvhJoint>,
    stack: &mut Vec<Open>,
    parent: Option<usize>,
    line: usize,
) -> Result<()> {
    let name = toks.expect("a joint name")?;
    if name.text == "{" || name.text == "}" {
        bail!("{}:{}: joint without a name", toks.src, name.line);
    }
    toks.expect_word("{")?;
    if stack.len() >= MAX_DEPTH {
        bail!(
            "{}:{line}: joint '{}' is nested {} deep, more than {MAX_DEPTH}: not a body's skeleton",
            toks.src,
            name.text,
            stack.len() + 1
        );
    }
    if joints.len() >= MAX_JOINTS {
        bail!(
            "{}:{line}: joint '{}' is joint {}, more than {MAX_JOINTS}: not a body's skeleton",
            toks.src,
            name.text,
            joints.len() + 1
        );
    }
    joints.push(BvhJoint {
        name: name.text.to_string(),
        parent,
        offset: Vec3::ZERO,
        channels: Vec::new(),
        channel_start: 0,
        end_site: None,
    });
    stack.push(Open {
        joint: joints.len() - 1,
        line,
        has_offset: false,
    });
    Ok(())
}

/// Parses `Frames:`, `Frame Time:` and the frame lines starting at line index `start`: the
/// frame count, frame time, motion and warnings. One frame line more than `Frames:` declares is
/// read, with a warning (some exporters write one; Blender and other readers accept it); more,
/// or fewer lines than declared, are errors.
fn parse_motion(
    lines: &[&str],
    start: usize,
    channels: &[(&str, Channel)],
    src: &str,
) -> Result<(usize, f64, Vec<f32>, Vec<String>)> {
    let num_channels = channels.len();
    let mut rest = lines
        .iter()
        .enumerate()
        .skip(start)
        .filter(|(_, l)| !l.trim().is_empty());
    let eof = lines.len().max(1);

    let Some((i, l)) = rest.next() else {
        bail!("{src}:{eof}: file ends before 'Frames:'")
    };
    let frames_line = i + 1;
    let value = l.trim().strip_prefix("Frames:").ok_or_else(|| {
        anyhow::anyhow!(
            "{src}:{frames_line}: expected 'Frames: <count>', found '{}'",
            l.trim()
        )
    })?;
    let num_frames: usize = value.trim().parse().map_err(|_| {
        anyhow::anyhow!(
            "{src}:{frames_line}: frame count '{}' is not a non-negative integer",
            value.trim()
        )
    })?;

    let Some((i, l)) = rest.next() else {
        bail!("{src}:{eof}: file ends before 'Frame Time:'")
    };
    let words: Vec<&str> = l.split_whitespace().collect();
    let ft = match words.as_slice() {
        ["Frame", "Time:", v] => *v,
        _ => bail!(
            "{src}:{}: expected 'Frame Time: <seconds>', found '{}'",
            i + 1,
            l.trim()
        ),
    };
    let frame_time: f64 = ft
        .parse()
        .ok()
        .filter(|t: &f64| t.is_finite() && (FRAME_TIME_S[0]..=FRAME_TIME_S[1]).contains(t))
        .ok_or_else(|| {
            anyhow::anyhow!(
                "{src}:{}: frame time '{ft}' is not a number of seconds in [{}, {}] (1,000 to 1 \
                 frames per second)",
                i + 1,
                FRAME_TIME_S[0],
                FRAME_TIME_S[1]
            )
        })?;

    let mut motion = Vec::with_capacity(num_frames.min(1 << 20) * num_channels);
    let mut count = 0usize;
    let mut extra_line = None;
    for (i, l) in rest {
        let line = i + 1;
        if count >= num_frames {
            match extra_line {
                None => extra_line = Some(line),
                Some(first) => bail!(
                    "{src}:{line}: more frame lines than 'Frames: {num_frames}' (line \
                     {frames_line}) declares: line {first} was one too many already"
                ),
            }
        }
        let mut n = 0usize;
        for w in l.split_whitespace() {
            n += 1;
            if n > num_channels {
                break;
            }
            let v = parse_f32(w).map_err(|_| {
                anyhow::anyhow!(
                    "{src}:{line}: frame {count}, value {}: '{w}' is not a finite number",
                    n - 1
                )
            })?;
            let (joint, channel) = channels[n - 1];
            let (limit, unit) = match channel {
                Channel::Xposition | Channel::Yposition | Channel::Zposition => {
                    (MAX_LENGTH, "units (100 m in millimetres)")
                }
                _ => (MAX_ROTATION_DEG, "degrees"),
            };
            if v.abs() > limit {
                bail!(
                    "{src}:{line}: frame {count}, {joint} {channel:?}: {w} is beyond ±{limit} {unit}"
                );
            }
            motion.push(v);
        }
        if n != num_channels {
            let found = l.split_whitespace().count();
            bail!("{src}:{line}: frame {count} has {found} values, the hierarchy has {num_channels} channels");
        }
        count += 1;
    }
    if count < num_frames {
        bail!(
            "{src}:{eof}: 'Frames: {num_frames}' (line {frames_line}) but the file has {count} frame lines (truncated?)"
        );
    }
    let warnings = extra_line
        .map(|line| {
            format!(
                "{src}:{line}: 'Frames: {num_frames}' (line {frames_line}) but the file has \
                 {count} frame lines; all {count} are read"
            )
        })
        .into_iter()
        .collect();
    Ok((count, frame_time, motion, warnings))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "HIERARCHY\r\nROOT Hips\r\n{\r\n\tOFFSET 0 0 0\r\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\r\n\
        \tJOINT Leg\r\n\t{\r\n\t\tOFFSET 1 -2 0\r\n\t\tCHANNELS 2 Yrotation Xposition \r\n\t\tEnd Site\r\n\t\t{\r\n\t\t\tOFFSET 0 -3 0\r\n\t\t}\r\n\t}\r\n}\r\n\
        MOTION\r\nFrames: 2\r\nFrame Time: .5\r\n\r\n1 2 3 0 0 0 0 0\r\n1 2 3 90 0 0 90 0.5 \r\n\r\n";

    #[test]
    fn parses_small_file_with_crlf_and_mixed_channels() {
        let b = Bvh::parse(SMALL, "small.bvh").unwrap();
        assert_eq!(b.joints.len(), 2);
        assert_eq!(b.num_frames, 2);
        assert_eq!(b.frame_time, 0.5);
        assert_eq!(b.num_channels, 8);
        assert_eq!(b.joints[1].channel_start, 6);
        assert_eq!(
            b.joints[1].channels,
            vec![Channel::Yrotation, Channel::Xposition]
        );
        assert_eq!(b.joints[1].end_site, Some(Vec3::new(0.0, -3.0, 0.0)));
        assert_eq!(b.joint_index("Leg"), Some(1));
        // Frame 1: root at (1,2,3) rotated 90° about Z; leg offset (1,-2,0) + x 0.5.
        let w = b.world_transforms(1);
        let leg = w[1].w_axis.truncate();
        // Rz(90) maps (1.5, -2, 0) to (2, 1.5, 0).
        assert!((leg - Vec3::new(3.0, 3.5, 3.0)).length() < 1e-5, "{leg}");
        // Leg rotation: Rz(90) * Ry(90).
        let expect =
            Quat::from_rotation_z(90f32.to_radians()) * Quat::from_rotation_y(90f32.to_radians());
        let (rot, _) = b.world_rt(1);
        assert!(rot[1].dot(expect).abs() > 1.0 - 1e-6);
    }

    #[test]
    fn values_no_body_has_are_refused_with_line_and_channel() {
        let edits = [
            (
                "1 2 3 0 0 0 0 0",
                "1 -1e30 3 0 0 0 0 0",
                ":20:",
                "Hips Yposition",
            ),
            (
                "1 2 3 0 0 0 0 0",
                "1e30 2 3 0 0 0 0 0",
                ":20:",
                "Hips Xposition",
            ),
            (
                "1 2 3 90 0 0 90 0.5",
                "1 2 3 1e9 0 0 90 0.5",
                ":21:",
                "Hips Zrotation",
            ),
            (
                "1 2 3 90 0 0 90 0.5",
                "1 2 3 90 0 0 90 2e5",
                ":21:",
                "Leg Xposition",
            ),
            ("OFFSET 1 -2 0", "OFFSET 1 -2e30 0", ":8:", "farther than"),
            ("Frame Time: .5", "Frame Time: 5", ":18:", "frame time"),
            ("Frame Time: .5", "Frame Time: 1e-9", ":18:", "frame time"),
        ];
        for (from, to, line, what) in edits {
            let err = format!(
                "{:#}",
                Bvh::parse(&SMALL.replace(from, to), "x.bvh").unwrap_err()
            );
            dihgen_testkit::assert_mentions(&err, &[&format!("x.bvh{line}"), what]);
        }
        // A 200,000-deep hierarchy stops at the 65th level, at once.
        let deep = 200_000;
        let mut text = String::from("HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\n");
        for i in 1..deep {
            text.push_str(&format!("JOINT J{i}\n{{\nOFFSET 0 1 0\n"));
        }
        text.push_str(&"}\n".repeat(deep));
        text.push_str("MOTION\nFrames: 0\nFrame Time: 0.03\n");
        let start = std::time::Instant::now();
        let err = format!("{:#}", Bvh::parse(&text, "deep.bvh").unwrap_err());
        assert!(start.elapsed().as_secs_f64() < 2.0);
        dihgen_testkit::assert_mentions(&err, &["deep.bvh:194:", "J64", "65 deep"]);
        // 513 joints side by side.
        let mut wide = String::from("HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\n");
        for i in 1..MAX_JOINTS + 1 {
            wide.push_str(&format!("JOINT J{i}\n{{\nOFFSET 0 1 0\n}}\n"));
        }
        wide.push_str("}\nMOTION\nFrames: 0\nFrame Time: 0.03\n");
        let err = format!("{:#}", Bvh::parse(&wide, "wide.bvh").unwrap_err());
        dihgen_testkit::assert_mentions(&err, &["wide.bvh:", "J512", "more than 512"]);
    }

    #[test]
    fn errors_name_the_line() {
        // (text replaced in SMALL, its replacement, the error's line, what the error says)
        let edits = [
            ("Xposition \r\n", "Wrotation\r\n", ":9:", "unknown channel"),
            ("0 0 0 0 0\r\n", "0 0 0 0\r\n", ":20:", "has 7 values"),
            ("90 0.5", "90 x", ":21:", "not a finite number"),
            ("Frames: 2", "Frames: 3", ":22:", "Frames: 3"),
            ("Frames: 2", "Frames: 0", ":21:", "more frame lines"),
            ("\t}\r\n}\r\n", "\t}\r\n", ":14:", "missing '}'"),
            (
                "\t}\r\n}\r\n",
                "\t}\r\n}\r\n}\r\n",
                ":16:",
                "expected 'ROOT'",
            ),
        ];
        let cases = edits
            .map(|(from, to, line, what)| (SMALL.replace(from, to), line, what))
            .into_iter()
            .chain([(SMALL[..50].to_string(), ":5:", "unexpected end")]);
        // One frame line more than declared is read, with a warning naming both counts.
        let one_more = Bvh::parse(&SMALL.replace("Frames: 2", "Frames: 1"), "x.bvh").unwrap();
        assert_eq!(one_more.num_frames, 2);
        assert_eq!(one_more.motion.len(), 16);
        assert_eq!(one_more.warnings.len(), 1);
        let w = &one_more.warnings[0];
        assert!(
            w.starts_with("x.bvh:21:") && w.contains("Frames: 1") && w.contains("2 frame lines"),
            "{w}"
        );
        assert!(Bvh::parse(SMALL, "x.bvh").unwrap().warnings.is_empty());
        for (text, line, what) in cases {
            let err = format!("{:#}", Bvh::parse(&text, "x.bvh").unwrap_err());
            dihgen_testkit::assert_mentions(&err, &[&format!("x.bvh{line}"), what]);
        }
    }
}
