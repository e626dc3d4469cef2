// Buffer layouts shared by the prepare, sort and draw stages. Python packs the same layout in
// drive_core/render/splat_renderer.py (pack_splats).

// A prepared (projected) splat: written by prepare.comp, read through prepared_rows.glsl.
struct PreparedSplat {
    vec4 center_depth_radius;  // pixel centre (x right, y down), view depth, 3-sigma radius (px)
    vec4 conic_opacity;        // inverse 2D covariance (a, b, c) as [[a, b], [b, c]], opacity
    vec4 color_minor;          // rgb, extent of the quad along the minor axis (px)
    vec4 major_axis;           // xy: major axis direction times its extent (px), z: extent in σ
};

// A quad's extent along each principal axis is where alpha falls below 1/255, at most this many σ.
#define MAX_EXTENT 3.0

// A corner of a splat's quad, 4 a sorted splat in draw order: written by quad_vertices.comp (and
// by cull_chunk.comp for the chunks after the first), read by splat_draw.glsl as vertex attributes.
struct QuadVertex {
    vec4 position_axes;  // clip-space xy; offset from the splat's centre in σ along its principal axes
    vec4 color;          // rgb, opacity
};

// Clip-space xy (depth aside) of `pixel` (x right, y down) in a viewport of that size.
vec2 clip_position(vec2 pixel, vec2 viewport) {
    return vec2(2.0 * pixel.x / viewport.x - 1.0, 1.0 - 2.0 * pixel.y / viewport.y);
}

// The minor axis of a prepared splat's quad: perpendicular to the major one, times its extent (px).
vec2 minor_axis(PreparedSplat p) {
    return normalize(vec2(-p.major_axis.y, p.major_axis.x)) * p.color_minor.w;
}

// Corner c (0..3: x = c & 1, y = c >> 1, 0 the low end) of a prepared splat's quad. The quad
// spans k standard deviations along each principal axis of the 2D covariance, where the conic is
// diagonal: dᵀ C d = |(u/σ_major, v/σ_minor)|² (k from prepare.comp).
QuadVertex quad_corner(PreparedSplat p, uint c, vec2 viewport) {
    vec2 corner = vec2(float(c & 1u), float(c >> 1u)) * 2.0 - 1.0;
    vec2 pixel = p.center_depth_radius.xy + corner.x * p.major_axis.xy + corner.y * minor_axis(p);
    return QuadVertex(vec4(clip_position(pixel, viewport), corner * p.major_axis.z),
                      vec4(p.color_minor.rgb, p.conic_opacity.w));
}

// Draw command for glDrawElementsIndirect: the draw chunks and their parts (draw_chunks.comp).
struct DrawElementsCommand {
    uint count; uint instances; uint first_index; int base_vertex; uint base_instance;
};

// Draw command for glDrawArraysIndirect; prepare.comp counts visible splats into instance_count.
#define DRAW_COMMAND_BUFFER(binding_point) \
    layout(std430, binding = binding_point) buffer DrawCommand { \
        uint vertex_count; uint instance_count; uint first_vertex; uint base_instance; \
    }

// Pixel rectangle (x right, y down) the visible splats' 3-sigma squares cover, clipped to the
// viewport, and the pixels their quads cover in all; prepare.comp widens the rectangle with
// atomics from (INT_MAX, INT_MAX, INT_MIN, INT_MIN) and adds up the quads from 0.
#define SCREEN_BOUNDS_BUFFER(binding_point) \
    layout(std430, binding = binding_point) buffer ScreenBounds { int bounds[4]; uint quad_pixels; }  /* x0 y0 x1 y1 */
