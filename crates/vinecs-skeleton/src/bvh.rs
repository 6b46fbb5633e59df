//! BVH motion capture files: a joint hierarchy with channels, and frames of channel
//! values, plus the mapping onto the DOF skeleton model.

use crate::error::SkeletonError;
use crate::model::{Dof, Joint, JointKind, Skeleton};
use crate::motion::Motion;
use crate::text::{LineCursor, cap, parse_f64, parse_usize};
use glam::DVec3;
use std::fmt::Write as _;
use std::path::Path;
use vinecs_geometry::FileError;
use vinecs_geometry::io::{read_text, write_atomic};

/// One BVH channel: a translation or a rotation about a coordinate axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BvhChannel {
    /// Translation along x (file units).
    Xposition,
    /// Translation along y (file units).
    Yposition,
    /// Translation along z (file units).
    Zposition,
    /// Rotation about x (degrees).
    Xrotation,
    /// Rotation about y (degrees).
    Yrotation,
    /// Rotation about z (degrees).
    Zrotation,
}

impl BvhChannel {
    const ALL: [BvhChannel; 6] = [
        BvhChannel::Xposition,
        BvhChannel::Yposition,
        BvhChannel::Zposition,
        BvhChannel::Xrotation,
        BvhChannel::Yrotation,
        BvhChannel::Zrotation,
    ];

    /// The channel's name in BVH files, e.g. `Xrotation`.
    pub fn name(self) -> &'static str {
        match self {
            BvhChannel::Xposition => "Xposition",
            BvhChannel::Yposition => "Yposition",
            BvhChannel::Zposition => "Zposition",
            BvhChannel::Xrotation => "Xrotation",
            BvhChannel::Yrotation => "Yrotation",
            BvhChannel::Zrotation => "Zrotation",
        }
    }

    /// The channel named `s` (case-sensitive, as BVH writes them).
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == s)
    }

    /// The unit axis the channel moves along or about.
    pub fn axis(self) -> DVec3 {
        match self {
            BvhChannel::Xposition | BvhChannel::Xrotation => DVec3::X,
            BvhChannel::Yposition | BvhChannel::Yrotation => DVec3::Y,
            BvhChannel::Zposition | BvhChannel::Zrotation => DVec3::Z,
        }
    }

    /// True for rotation channels.
    pub fn is_rotation(self) -> bool {
        matches!(
            self,
            BvhChannel::Xrotation | BvhChannel::Yrotation | BvhChannel::Zrotation
        )
    }
}

/// A BVH joint (`ROOT` or `JOINT`) with its end sites.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    /// Joint name.
    pub name: String,
    /// Parent joint index (parents precede children, depth-first file order).
    pub parent: Option<usize>,
    /// `OFFSET` from the parent, file units.
    pub offset: DVec3,
    /// Channels in file order.
    pub channels: Vec<BvhChannel>,
    /// Offsets of the joint's `End Site` children, file units.
    pub end_sites: Vec<DVec3>,
}

/// A whole BVH file, values in file units and degrees.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhFile {
    /// Joints in depth-first file order.
    pub joints: Vec<BvhJoint>,
    /// Number of frames.
    pub frame_count: usize,
    /// Seconds per frame.
    pub frame_time: f64,
    /// Channel values, `frame_count × channel_count()`, frame-major, channels in joint order.
    pub values: Vec<f64>,
}

/// Deepest joint nesting accepted by the parser.
const MAX_DEPTH: usize = 1000;

struct Tokens<'a> {
    c: LineCursor<'a>,
    line_toks: Vec<&'a str>,
    pos: usize,
    line: usize,
}

impl<'a> Tokens<'a> {
    fn next(&mut self) -> Option<(usize, &'a str)> {
        while self.pos >= self.line_toks.len() {
            let (n, l) = self.c.next_nonblank()?;
            self.line_toks = l.split_ascii_whitespace().collect();
            self.pos = 0;
            self.line = n;
        }
        self.pos += 1;
        Some((self.line, self.line_toks[self.pos - 1]))
    }

    fn expect(&mut self, field: &str) -> Result<(usize, &'a str), FileError> {
        self.next().ok_or_else(|| {
            FileError::parse(
                self.c.path,
                self.c.line + 1,
                field,
                "unexpected end of file",
            )
        })
    }

    /// The next token, which must be `word`; `field` names it in errors.
    fn expect_word(&mut self, word: &str, field: &str) -> Result<(), FileError> {
        let (n, found) = self.expect(field)?;
        if found != word {
            return Err(FileError::parse(
                self.c.path,
                n,
                field,
                format!("expected `{word}`, found `{found}`"),
            ));
        }
        Ok(())
    }

    /// The remaining tokens of the current line, joined by single spaces.
    fn rest_of_line(&mut self) -> String {
        let s = self.line_toks[self.pos.min(self.line_toks.len())..].join(" ");
        self.pos = self.line_toks.len();
        s
    }
}

/// Reads a BVH file.
pub fn read_bvh(path: &Path) -> Result<BvhFile, FileError> {
    parse_bvh(&read_text(path)?, path)
}

/// Parses the text of a BVH file (`path` names it in errors).
pub fn parse_bvh(text: &str, path: &Path) -> Result<BvhFile, FileError> {
    let mut t = Tokens {
        c: LineCursor::new(text, path),
        line_toks: Vec::new(),
        pos: 0,
        line: 0,
    };
    t.expect_word("HIERARCHY", "HIERARCHY")?;
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut stack: Vec<usize> = Vec::new();
    let mut has_offset: Vec<bool> = Vec::new();
    loop {
        let (n, tok) = t.expect("hierarchy")?;
        match tok {
            "ROOT" | "JOINT" => {
                if tok == "ROOT" && !stack.is_empty() {
                    return Err(FileError::parse(path, n, "ROOT", "ROOT inside a joint"));
                }
                if tok == "JOINT" && stack.is_empty() {
                    return Err(FileError::parse(path, n, "JOINT", "JOINT outside ROOT"));
                }
                if stack.len() >= MAX_DEPTH {
                    return Err(FileError::parse(path, n, tok, "nesting too deep"));
                }
                let name = t.rest_of_line();
                if name.is_empty() {
                    return Err(FileError::parse(path, n, "joint name", "missing"));
                }
                t.expect_word("{", "{")?;
                joints.push(BvhJoint {
                    name,
                    parent: stack.last().copied(),
                    offset: DVec3::ZERO,
                    channels: Vec::new(),
                    end_sites: Vec::new(),
                });
                has_offset.push(false);
                stack.push(joints.len() - 1);
            }
            "End" => {
                let (n1, s) = t.expect("End Site")?;
                let Some(&j) = stack.last() else {
                    return Err(FileError::parse(
                        path,
                        n,
                        "End Site",
                        "End Site outside a joint",
                    ));
                };
                if s != "Site" {
                    return Err(FileError::parse(
                        path,
                        n1,
                        "End Site",
                        format!("expected `Site`, found `{s}`"),
                    ));
                }
                t.expect_word("{", "{")?;
                t.expect_word("OFFSET", "End Site OFFSET")?;
                let off = read_vec3(&mut t, path, "End Site offset")?;
                t.expect_word("}", "}")?;
                joints[j].end_sites.push(off);
            }
            "OFFSET" => {
                let Some(&j) = stack.last() else {
                    return Err(FileError::parse(
                        path,
                        n,
                        "OFFSET",
                        "OFFSET outside a joint",
                    ));
                };
                if has_offset[j] {
                    return Err(FileError::parse(
                        path,
                        n,
                        "OFFSET",
                        "second OFFSET for a joint",
                    ));
                }
                joints[j].offset = read_vec3(&mut t, path, "joint offset")?;
                has_offset[j] = true;
            }
            "CHANNELS" => {
                let Some(&j) = stack.last() else {
                    return Err(FileError::parse(
                        path,
                        n,
                        "CHANNELS",
                        "CHANNELS outside a joint",
                    ));
                };
                if !joints[j].channels.is_empty() {
                    return Err(FileError::parse(
                        path,
                        n,
                        "CHANNELS",
                        "second CHANNELS for a joint",
                    ));
                }
                let (n1, k) = t.expect("channel count")?;
                let k = parse_usize(Some(k), path, n1, "channel count")?;
                if k > 6 {
                    return Err(FileError::parse(
                        path,
                        n1,
                        "channel count",
                        format!("{k} channels (at most 6)"),
                    ));
                }
                for _ in 0..k {
                    let (n2, c) = t.expect("channel")?;
                    let ch = BvhChannel::from_name(c).ok_or_else(|| {
                        FileError::parse(path, n2, "channel", format!("unknown channel `{c}`"))
                    })?;
                    if joints[j].channels.contains(&ch) {
                        return Err(FileError::parse(
                            path,
                            n2,
                            "channel",
                            format!("channel `{c}` given twice"),
                        ));
                    }
                    joints[j].channels.push(ch);
                }
            }
            "}" => {
                if stack.pop().is_none() {
                    return Err(FileError::parse(path, n, "}", "unbalanced `}`"));
                }
            }
            "MOTION" => {
                if !stack.is_empty() {
                    return Err(FileError::parse(
                        path,
                        n,
                        "MOTION",
                        "MOTION before the hierarchy is closed",
                    ));
                }
                if t.pos < t.line_toks.len() {
                    return Err(FileError::parse(
                        path,
                        n,
                        "MOTION",
                        "unexpected text after MOTION",
                    ));
                }
                break;
            }
            other => {
                return Err(FileError::parse(
                    path,
                    n,
                    "hierarchy",
                    format!("unexpected `{other}`"),
                ));
            }
        }
    }
    if joints.is_empty() {
        return Err(FileError::invalid(path, "no ROOT joint"));
    }
    let mut c = t.c;
    let (n, l) = c.expect("Frames")?;
    let frames = l.trim().strip_prefix("Frames:").ok_or_else(|| {
        FileError::parse(
            path,
            n,
            "Frames",
            format!("expected `Frames: N`, found `{}`", l.trim()),
        )
    })?;
    let frame_count = parse_usize(Some(frames.trim()), path, n, "Frames")?;
    let (n, l) = c.expect("Frame Time")?;
    let ft = l.trim().strip_prefix("Frame Time:").ok_or_else(|| {
        FileError::parse(
            path,
            n,
            "Frame Time",
            format!("expected `Frame Time: t`, found `{}`", l.trim()),
        )
    })?;
    let frame_time = parse_f64(Some(ft.trim()), path, n, "Frame Time")?;
    let nc: usize = joints.iter().map(|j| j.channels.len()).sum();
    let mut values = Vec::with_capacity(cap(frame_count).saturating_mul(nc).min(1 << 24));
    if nc > 0 {
        for f in 0..frame_count {
            let (n, l) = c.next_nonblank().ok_or_else(|| {
                FileError::parse(
                    path,
                    c.line + 1,
                    "frame",
                    format!("file ends after {f} of {frame_count} frames"),
                )
            })?;
            let before = values.len();
            for (k, tok) in l.split_ascii_whitespace().enumerate() {
                if k >= nc {
                    return Err(FileError::parse(
                        path,
                        n,
                        "frame",
                        format!("more than {nc} channel values"),
                    ));
                }
                match tok.parse::<f64>() {
                    Ok(v) if v.is_finite() => values.push(v),
                    _ => {
                        return Err(FileError::parse(
                            path,
                            n,
                            format!("channel {k}"),
                            format!("`{tok}` is not a finite number"),
                        ));
                    }
                }
            }
            if values.len() - before != nc {
                return Err(FileError::parse(
                    path,
                    n,
                    "frame",
                    format!("{} channel values, expected {nc}", values.len() - before),
                ));
            }
        }
    }
    if let Some((n, _)) = c.next_nonblank() {
        return Err(FileError::parse(
            path,
            n,
            "frame",
            format!("more frames than the {frame_count} declared"),
        ));
    }
    Ok(BvhFile {
        joints,
        frame_count,
        frame_time,
        values,
    })
}

fn read_vec3(t: &mut Tokens, path: &Path, field: &str) -> Result<DVec3, FileError> {
    let mut v = [0.0; 3];
    for x in &mut v {
        let (n, tok) = t.expect(field)?;
        *x = parse_f64(Some(tok), path, n, field)?;
    }
    Ok(DVec3::from(v))
}

/// Writes a BVH file atomically (shortest round-trip number formatting).
pub fn write_bvh(path: &Path, bvh: &BvhFile) -> Result<(), FileError> {
    let nj = bvh.joints.len();
    // The writer emits joints depth-first; values follow joint index order, so the
    // joints must already be in depth-first order.
    let mut order = Vec::with_capacity(nj);
    let mut stack: Vec<usize> = (0..nj)
        .filter(|&j| bvh.joints[j].parent.is_none())
        .rev()
        .collect();
    while let Some(j) = stack.pop() {
        order.push(j);
        if order.len() > nj {
            break;
        }
        stack.extend((0..nj).rev().filter(|&c| bvh.joints[c].parent == Some(j)));
    }
    if order != (0..nj).collect::<Vec<_>>() || nj == 0 {
        return Err(FileError::invalid(
            path,
            "joints are not in depth-first order (or there are none)",
        ));
    }
    if bvh.values.len() != bvh.frame_count * bvh.channel_count() {
        return Err(FileError::invalid(
            path,
            "values do not match frames × channels",
        ));
    }
    if !bvh.values.iter().all(|v| v.is_finite()) || !bvh.frame_time.is_finite() {
        return Err(FileError::invalid(path, "non-finite values"));
    }
    let mut o = String::with_capacity(bvh.values.len() * 10 + 4096);
    o.push_str("HIERARCHY\n");
    let mut depth: Vec<usize> = vec![0; nj];
    let mut open: Vec<usize> = Vec::new();
    let close = |o: &mut String, open: &mut Vec<usize>, j: usize, depth: &[usize]| {
        let ind = "\t".repeat(depth[j]);
        for e in &bvh.joints[j].end_sites {
            let _ = writeln!(
                o,
                "{ind}\tEnd Site\n{ind}\t{{\n{ind}\t\tOFFSET {} {} {}\n{ind}\t}}",
                e.x, e.y, e.z
            );
        }
        let _ = writeln!(o, "{ind}}}");
        open.pop();
    };
    for j in 0..nj {
        let jt = &bvh.joints[j];
        while let Some(&top) = open.last() {
            if Some(top) == jt.parent {
                break;
            }
            close(&mut o, &mut open, top, &depth);
        }
        depth[j] = open.len();
        let ind = "\t".repeat(depth[j]);
        let kw = if jt.parent.is_none() { "ROOT" } else { "JOINT" };
        if jt.name.trim().is_empty() || jt.name.contains('\n') {
            return Err(FileError::invalid(
                path,
                format!("joint {j} has an unwritable name"),
            ));
        }
        let _ = writeln!(o, "{ind}{kw} {}\n{ind}{{", jt.name);
        let _ = writeln!(
            o,
            "{ind}\tOFFSET {} {} {}",
            jt.offset.x, jt.offset.y, jt.offset.z
        );
        if !jt.channels.is_empty() {
            let _ = write!(o, "{ind}\tCHANNELS {}", jt.channels.len());
            for c in &jt.channels {
                let _ = write!(o, " {}", c.name());
            }
            o.push('\n');
        }
        open.push(j);
    }
    while let Some(&top) = open.last() {
        close(&mut o, &mut open, top, &depth);
    }
    let _ = writeln!(
        o,
        "MOTION\nFrames: {}\nFrame Time: {}",
        bvh.frame_count, bvh.frame_time
    );
    let nc = bvh.channel_count();
    if nc > 0 {
        for f in bvh.values.chunks(nc) {
            let mut first = true;
            for v in f {
                if !first {
                    o.push(' ');
                }
                first = false;
                let _ = write!(o, "{v}");
            }
            o.push('\n');
        }
    }
    write_atomic(path, |w| w.write_all(o.as_bytes()))
}

impl BvhFile {
    /// Total number of channels (values per frame).
    pub fn channel_count(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// Total number of end sites.
    pub fn end_site_count(&self) -> usize {
        self.joints.iter().map(|j| j.end_sites.len()).sum()
    }

    /// Index of the joint with this name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The channel values of frame `i`, or `None` when out of range.
    pub fn frame(&self, i: usize) -> Option<&[f64]> {
        let nc = self.channel_count();
        if i >= self.frame_count {
            return None;
        }
        self.values.get(i * nc..(i + 1) * nc)
    }

    /// Rest-pose positions (file units) of every joint and end site.
    fn rest_points(&self) -> Vec<DVec3> {
        let mut pos: Vec<DVec3> = Vec::with_capacity(self.joints.len());
        let mut pts = Vec::new();
        for j in &self.joints {
            let p = match j.parent {
                Some(p) if p < pos.len() => pos[p] + j.offset,
                _ => j.offset,
            };
            pos.push(p);
            pts.push(p);
            for e in &j.end_sites {
                pts.push(p + *e);
            }
        }
        pts
    }

    /// Guesses metres per file unit from the rest skeleton's size, assuming a human
    /// about 1.7 m tall: 1.7 / (largest extent of the rest joints and end sites along
    /// an axis), snapped to a common unit (mm 0.001, cm 0.01, inch 0.0254, CMU's
    /// 0.056444, m 1.0) when within a factor 1.45 of it. 1.0 for a degenerate skeleton.
    pub fn infer_units_to_metres(&self) -> f64 {
        let pts = self.rest_points();
        let (mut lo, mut hi) = (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN));
        for p in &pts {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let extent = (hi - lo).max_element();
        if !(extent.is_finite() && extent > 0.0) {
            return 1.0;
        }
        let est = 1.7 / extent;
        [0.001, 0.01, 0.0254, 0.056444, 1.0]
            .into_iter()
            .find(|&u| (est / u).max(u / est) < 1.45)
            .unwrap_or(est)
    }

    /// Maps the file onto the DOF skeleton model.
    ///
    /// Each BVH joint becomes a chain of single-axis joints: its position channels
    /// first (prismatic joints along x/y/z, DOF weight `units_to_metres`), then its
    /// rotation channels in file order (revolute joints about x/y/z, DOF weight
    /// π/180, so DOF values stay in degrees), composing intrinsically:
    /// `R = R_first · R_second · R_third`. The first joint of the chain carries the
    /// offset, the others have zero offset. Chain joints are named
    /// `{joint}_{channel}` except the last, which takes the BVH joint's name and
    /// carries its full frame; DOFs are named `{joint}_{channel}`. A joint with no
    /// channels becomes one fixed joint.
    ///
    /// Position channels are absolute: for a joint that has them (the root), the
    /// `OFFSET` is not added (it is dropped), so the joint's position equals the
    /// channel values × `units_to_metres`. End sites become zero-DOF joints named
    /// `{joint}_End` (then `_End1`, …) so bones to them exist.
    ///
    /// The motion holds the file's values (degrees, file units) per DOF, frame ids
    /// 0.., and the frame time. Fails when the result is not a valid skeleton
    /// (duplicate joint names, a non-finite `units_to_metres`).
    pub fn to_skeleton(&self, units_to_metres: f64) -> Result<(Skeleton, Motion), SkeletonError> {
        let mut joints: Vec<Joint> = Vec::new();
        let mut dofs: Vec<Dof> = Vec::new();
        let mut source: Vec<usize> = Vec::new(); // channel index of each DOF
        let mut last_of: Vec<usize> = Vec::with_capacity(self.joints.len());
        let mut channel_base = 0usize;
        for bj in &self.joints {
            let parent = bj.parent.and_then(|p| last_of.get(p).copied());
            let mut order: Vec<usize> = (0..bj.channels.len())
                .filter(|&k| !bj.channels[k].is_rotation())
                .collect();
            order.extend((0..bj.channels.len()).filter(|&k| bj.channels[k].is_rotation()));
            let has_position = order.len() > bj.channels.iter().filter(|c| c.is_rotation()).count();
            let offset = if has_position {
                DVec3::ZERO
            } else {
                bj.offset * units_to_metres
            };
            if order.is_empty() {
                joints.push(Joint {
                    name: bj.name.clone(),
                    kind: JointKind::Revolute,
                    parent,
                    offset,
                    axis: DVec3::X,
                    scale: 1.0,
                });
            }
            for (i, &k) in order.iter().enumerate() {
                let ch = bj.channels[k];
                let last = i + 1 == order.len();
                let name = if last {
                    bj.name.clone()
                } else {
                    format!("{}_{}", bj.name, ch.name())
                };
                let (kind, weight) = if ch.is_rotation() {
                    (JointKind::Revolute, 1f64.to_radians())
                } else {
                    (JointKind::Prismatic, units_to_metres)
                };
                let ji = joints.len();
                joints.push(Joint {
                    name,
                    kind,
                    parent: if i == 0 { parent } else { Some(ji - 1) },
                    offset: if i == 0 { offset } else { DVec3::ZERO },
                    axis: ch.axis(),
                    scale: 1.0,
                });
                dofs.push(Dof {
                    name: format!("{}_{}", bj.name, ch.name()),
                    limits: None,
                    targets: vec![(ji, weight)],
                });
                source.push(channel_base + k);
            }
            let last = joints.len() - 1;
            last_of.push(last);
            for (e, off) in bj.end_sites.iter().enumerate() {
                let name = if e == 0 {
                    format!("{}_End", bj.name)
                } else {
                    format!("{}_End{e}", bj.name)
                };
                joints.push(Joint {
                    name,
                    kind: JointKind::Revolute,
                    parent: Some(last),
                    offset: *off * units_to_metres,
                    axis: DVec3::X,
                    scale: 1.0,
                });
            }
            channel_base += bj.channels.len();
        }
        let nc = self.channel_count();
        let mut motion = Motion::new(dofs.len());
        motion.frame_time = Some(self.frame_time);
        motion.values.reserve(self.frame_count * dofs.len());
        for f in 0..self.frame_count {
            let Some(vals) = self.values.get(f * nc..(f + 1) * nc) else {
                break;
            };
            motion.frame_ids.push(f as i64);
            motion.values.extend(source.iter().map(|&s| vals[s]));
        }
        let skeleton = Skeleton {
            joints,
            dofs,
            ..Default::default()
        };
        skeleton.validate()?;
        Ok((skeleton, motion))
    }
}

/// Angles `(z, y, x)` in radians with `r = Rz(z) · Ry(y) · Rx(x)`.
fn euler_zyx(r: glam::DMat3) -> (f64, f64, f64) {
    // Columns: r.x_axis = (r00, r10, r20), r.y_axis = (r01, r11, r21), r.z_axis = (r02, r12, r22).
    let r20 = r.x_axis.z.clamp(-1.0, 1.0);
    let y = (-r20).asin();
    if r20.abs() < 1.0 - 1e-12 {
        let z = r.x_axis.y.atan2(r.x_axis.x);
        let x = r.y_axis.z.atan2(r.z_axis.z);
        (z, y, x)
    } else {
        // Gimbal lock: only z ∓ x is defined; put it all in z.
        let z = (-r.y_axis.x).atan2(r.y_axis.y);
        (z, y, 0.0)
    }
}

impl BvhFile {
    /// Writes a DOF skeleton and its motion as BVH, in `units_per_metre` file units
    /// (100 for centimetres) and degrees. Each chain of zero-offset single-child joints
    /// (one articulated joint, whatever its axes) becomes one BVH joint named after the
    /// chain's last joint, with `Zrotation Yrotation Xrotation` channels holding the
    /// Euler angles of the chain's local rotation (so BVH's usual ±180° wrap appears);
    /// the root chain also gets `X/Y/Zposition`. A leaf joint that no DOF moves becomes
    /// an end site. The rest pose of the file is the skeleton's zero pose. Fails, naming
    /// the joint, when a joint other than the root translates, or on a bad pose.
    pub fn from_skeleton(
        skeleton: &Skeleton,
        motion: &Motion,
        units_per_metre: f64,
    ) -> Result<BvhFile, String> {
        let n = skeleton.joints.len();
        if motion.dof_count != skeleton.dofs.len() {
            return Err(format!(
                "the motion has {} DOFs, the skeleton {}",
                motion.dof_count,
                skeleton.dofs.len()
            ));
        }
        let mut driven = vec![false; n];
        for dof in &skeleton.dofs {
            for &(j, w) in &dof.targets {
                if w != 0.0 {
                    driven[j] = true;
                }
            }
        }
        let children: Vec<Vec<usize>> = (0..n).map(|j| skeleton.children(j)).collect();
        let is_end = |j: usize| children[j].is_empty() && !driven[j];
        // Chains: a joint continues its parent's chain when it sits on it as its only child.
        let mut chain_of = vec![usize::MAX; n];
        let mut chains: Vec<Vec<usize>> = Vec::new();
        for j in 0..n {
            let joint = &skeleton.joints[j];
            if joint.scale != 1.0 {
                return Err(format!("joint `{}` has scale {}", joint.name, joint.scale));
            }
            match joint.parent {
                Some(p) if joint.offset == DVec3::ZERO && children[p].len() == 1 && !is_end(j) => {
                    chain_of[j] = chain_of[p];
                    chains[chain_of[p]].push(j);
                }
                Some(_) if is_end(j) => {}
                _ => {
                    chain_of[j] = chains.len();
                    chains.push(vec![j]);
                }
            }
        }
        for chain in &chains {
            let root = skeleton.joints[chain[0]].parent.is_none();
            if let Some(&j) = chain
                .iter()
                .find(|&&j| !root && driven[j] && skeleton.joints[j].kind == JointKind::Prismatic)
            {
                return Err(format!(
                    "joint `{}` translates; BVH holds translations only at the root",
                    skeleton.joints[j].name
                ));
            }
        }
        // BVH lists joints depth-first.
        let mut order = Vec::with_capacity(chains.len());
        let mut stack: Vec<usize> = (0..chains.len())
            .filter(|&c| skeleton.joints[chains[c][0]].parent.is_none())
            .rev()
            .collect();
        while let Some(c) = stack.pop() {
            order.push(c);
            let last = *chains[c].last().expect("non-empty chain");
            stack.extend(
                children[last]
                    .iter()
                    .rev()
                    .filter(|&&k| !is_end(k))
                    .map(|&k| chain_of[k]),
            );
        }
        let mut new_index = vec![0; chains.len()];
        for (i, &c) in order.iter().enumerate() {
            new_index[c] = i;
        }
        let rotating = |c: usize| {
            chains[c]
                .iter()
                .any(|&j| driven[j] && skeleton.joints[j].kind == JointKind::Revolute)
        };
        let translating = |c: usize| {
            chains[c]
                .iter()
                .any(|&j| driven[j] && skeleton.joints[j].kind == JointKind::Prismatic)
        };
        let joints: Vec<BvhJoint> = order
            .iter()
            .map(|&c| {
                let chain = &chains[c];
                let first = &skeleton.joints[chain[0]];
                let last = *chain.last().expect("non-empty chain");
                let mut channels = Vec::new();
                if translating(c) {
                    channels.extend([
                        BvhChannel::Xposition,
                        BvhChannel::Yposition,
                        BvhChannel::Zposition,
                    ]);
                }
                if rotating(c) {
                    channels.extend([
                        BvhChannel::Zrotation,
                        BvhChannel::Yrotation,
                        BvhChannel::Xrotation,
                    ]);
                }
                let mut end_sites: Vec<DVec3> = children[last]
                    .iter()
                    .filter(|&&k| is_end(k))
                    .map(|&k| skeleton.joints[k].offset * units_per_metre)
                    .collect();
                if children[last].is_empty() {
                    end_sites.push(DVec3::ZERO);
                }
                BvhJoint {
                    name: skeleton.joints[last].name.clone(),
                    parent: first.parent.map(|p| new_index[chain_of[p]]),
                    offset: first.offset * units_per_metre,
                    channels,
                    end_sites,
                }
            })
            .collect();
        let channels: usize = joints.iter().map(|j| j.channels.len()).sum();
        let mut values = Vec::with_capacity(motion.len() * channels);
        for f in 0..motion.len() {
            let g = skeleton
                .global_transforms(motion.frame(f))
                .map_err(|e| format!("frame {f}: {e}"))?;
            for &c in &order {
                let chain = &chains[c];
                let last = *chain.last().expect("non-empty chain");
                let local = match skeleton.joints[chain[0]].parent {
                    Some(p) => g[p].inverse() * g[last],
                    None => g[last],
                };
                if translating(c) {
                    values.extend((local.translation * units_per_metre).to_array());
                } else {
                    let want = skeleton.joints[chain[0]].offset;
                    if (local.translation - want).length() > 1e-6 * (1.0 + want.length()) {
                        return Err(format!(
                            "joint `{}` translates; BVH holds translations only at the root",
                            skeleton.joints[last].name
                        ));
                    }
                }
                if rotating(c) {
                    let (z, y, x) = euler_zyx(local.matrix3);
                    values.extend([z.to_degrees(), y.to_degrees(), x.to_degrees()]);
                }
            }
        }
        Ok(BvhFile {
            joints,
            frame_count: motion.len(),
            frame_time: motion.frame_time.unwrap_or(1.0 / 30.0),
            values,
        })
    }
}
