// Off-screen depth + silhouette pass.
//
// Vertex positions arrive in the OpenCV camera frame (x right, y down, z forward, meters). The
// projection constants are derived on the CPU from the pinhole intrinsics (see
// crates/dihgen-render/src/lib.rs) and baked in as pipeline-overridable constants. Depth testing
// uses a reversed-z depth buffer; the metric depth is the perspective-correctly interpolated
// camera z, written bit for bit (bitcast) to an R32Uint target: unlike R32Float, that format is
// renderable on every backend (also GLES).
//
// Each draw is one run of a mesh's triangles with one part id; its instance attribute packs
// `mask | part << 8`. `fs_main` writes depth + mask, `fs_parts` also the part id to a third
// target (pipelines built without part maps use `fs_main`).

// clip.x = kx * x + bx * z
override kx: f32;
override bx: f32;
// clip.y = ky * y + by * z
override ky: f32;
override by: f32;
// clip.z = za * z + zb (1 at the near plane, 0 at the far plane)
override za: f32;
override zb: f32;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) z: f32,
    @location(1) @interpolate(flat) ids: u32,
}

@vertex
fn vs_main(@location(0) p: vec3<f32>, @location(1) ids: u32) -> VsOut {
    var out: VsOut;
    out.clip = vec4<f32>(kx * p.x + bx * p.z, ky * p.y + by * p.z, za * p.z + zb, p.z);
    out.z = p.z;
    out.ids = ids;
    return out;
}

struct FsOut {
    @location(0) depth: u32,
    @location(1) mask: u32,
}

@fragment
fn fs_main(in: VsOut) -> FsOut {
    var out: FsOut;
    out.depth = bitcast<u32>(in.z);
    out.mask = in.ids & 0xffu;
    return out;
}

struct FsPartsOut {
    @location(0) depth: u32,
    @location(1) mask: u32,
    @location(2) part: u32,
}

@fragment
fn fs_parts(in: VsOut) -> FsPartsOut {
    var out: FsPartsOut;
    out.depth = bitcast<u32>(in.z);
    out.mask = in.ids & 0xffu;
    out.part = (in.ids >> 8u) & 0xffu;
    return out;
}
