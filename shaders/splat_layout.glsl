// Buffer layouts shared by the prepare, sort and draw stages. Python packs the same layout in
// drive_core/render/splat_renderer.py (pack_splats).

// A prepared (projected) splat: written by prepare.comp, read by splat_draw.glsl.
struct PreparedSplat {
    vec4 center_depth_radius;  // pixel centre (x right, y down), view depth, 3-sigma radius (px)
    vec4 conic_opacity;        // inverse 2D covariance (a, b, c) as [[a, b], [b, c]], opacity
    vec4 color_minor;          // rgb, extent of the quad along the minor axis (px)
    vec4 major_axis;           // xy: major axis direction times its extent (px), z: extent in σ
};

// A quad's extent along each principal axis is where alpha falls below 1/255, at most this many σ.
#define MAX_EXTENT 3.0

// A corner of a splat's quad, 4 a sorted splat in draw order: written by quad_vertices.comp (and
// cull_chunk.comp for a clipped quad), read by splat_draw.glsl as vertex attributes.
struct QuadVertex {
    vec4 position_axes;  // clip-space xy; offset from the splat's centre in σ along its principal axes
    vec4 color;          // rgb, opacity
};

// Clip-space xy (depth aside) of `pixel` (x right, y down) in a viewport of that size.
vec2 clip_position(vec2 pixel, vec2 viewport) {
    return vec2(2.0 * pixel.x / viewport.x - 1.0, 1.0 - 2.0 * pixel.y / viewport.y);
}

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
