// Off-screen depth + silhouette pass.
//
// Vertex positions arrive in the OpenCV camera frame (x right, y down, z forward, meters). The
// projection constants are derived on the CPU from the pinhole intrinsics (see src/render.rs) and
// baked in as pipeline-overridable constants. Depth testing uses a reversed-z depth buffer; the
// metric depth is the perspective-correctly interpolated camera z, written bit for bit (bitcast)
// to an R32Uint target: unlike R32Float, that format is renderable on every backend (also GLES).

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
    @location(1) @interpolate(flat) mask: u32,
}

@vertex
fn vs_main(@location(0) p: vec3<f32>, @location(1) mask: u32) -> VsOut {
    var out: VsOut;
    out.clip = vec4<f32>(kx * p.x + bx * p.z, ky * p.y + by * p.z, za * p.z + zb, p.z);
    out.z = p.z;
    out.mask = mask;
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
    out.mask = in.mask;
    return out;
}
