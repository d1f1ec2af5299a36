//! "Check against ground truth": the Monte Carlo reference of a client's
//! current view, rendered in the background in passes of growing samples
//! per pixel (1, 4, 16, … up to the request), each pass compared with the
//! client's SH image of the same view (`polylight compare`'s metrics and
//! heatmap). Cancellable between passes.

use crate::protocol::REFERENCE_MAGIC;
use polylight_core::metrics::{compare, error_heatmap};
use polylight_core::progress::Progress;
use polylight_core::render::film::Image;
use polylight_core::render::reference::ReferenceSettings;
use polylight_core::scene::Scene;
use polylight_core::tonemap::{Rgb8Image, ToneMap};
use polylight_engine::{Change, Method, Renderer};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

/// Progress and cancellation of one reference job.
#[derive(Debug)]
pub(crate) struct RefProgress {
    pub(crate) done: AtomicU64,
    pub(crate) total: u64,
    pub(crate) cancel: AtomicBool,
    pub(crate) started: Instant,
}

impl RefProgress {
    pub(crate) fn new(total: u64) -> Self {
        Self { done: AtomicU64::new(0), total, cancel: AtomicBool::new(false), started: Instant::now() }
    }
}

impl Progress for RefProgress {
    fn inc(&self, n: u64) {
        self.done.fetch_add(n, Ordering::Relaxed);
    }

    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

/// One finished pass: its JSON message and two binary images.
#[derive(Debug)]
pub(crate) struct RefPass {
    pub(crate) json: String,
    pub(crate) reference_png: Vec<u8>,
    pub(crate) heatmap_png: Vec<u8>,
}

/// The passes' samples per pixel: 1, 4, 16, … below `spp`, then `spp`.
pub(crate) fn passes(spp: u32) -> Vec<u32> {
    let mut v: Vec<u32> = std::iter::successors(Some(1u32), |s| s.checked_mul(4)).take_while(|s| *s < spp).collect();
    v.push(spp);
    v
}

/// Pixel units of the whole job (progress `total`).
pub(crate) fn total_units(scene: &Scene, spp: u32) -> u64 {
    let cam = scene.camera();
    (cam.width() * cam.height()) as u64 * passes(spp).len() as u64
}

/// PNG bytes of an 8-bit image (empty on an encoder failure).
pub(crate) fn png(img: &Rgb8Image) -> Vec<u8> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    let ok = image::codecs::png::PngEncoder::new(&mut out).write_image(
        &img.as_bytes(),
        img.width as u32,
        img.height as u32,
        image::ExtendedColorType::Rgb8,
    );
    if ok.is_err() {
        out.clear();
    }
    out
}

/// A binary image message: `PLVR`, kind (1 = reference, 2 = heatmap,
/// 3 = vertex cube map), pass spp (kind 3: the vertex index), byte length,
/// then the PNG.
pub(crate) fn image_message(kind: u32, spp: u32, png: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(16 + png.len());
    out.extend_from_slice(&REFERENCE_MAGIC);
    for v in [kind, spp, png.len() as u32] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(png);
    out
}

/// Runs the passes; `send` gets each finished pass and returns false to stop.
pub(crate) fn run(
    mut renderer: Renderer,
    sh: &Image,
    spp: u32,
    exposure: f64,
    progress: &RefProgress,
    send: &mut dyn FnMut(RefPass) -> bool,
) {
    let tone = ToneMap { exposure };
    for pass in passes(spp) {
        if progress.cancelled() {
            return;
        }
        // The visibility definition of the session's SH frames (physical by
        // default), so that the check compares like with like.
        let visibility = renderer.settings().reference.visibility;
        let settings = ReferenceSettings { spp: pass, seed: 0, visibility };
        let change = Change {
            method: Some(Method::Reference),
            reference: Some(settings),
            per_vertex: Some(false),
            ..Change::default()
        };
        let t = Instant::now();
        let json = match renderer.apply(change).and_then(|_| renderer.reference(progress)) {
            Ok(r) => match (compare(sh, &r.image, &tone), error_heatmap(sh, &r.image, None)) {
                (Ok(c), Ok((heat, scale))) => {
                    let msg = serde_json::json!({
                        "type": "reference",
                        "pass_spp": pass,
                        "spp": spp,
                        "final": pass == spp,
                        "width": sh.width,
                        "height": sh.height,
                        "seconds": t.elapsed().as_secs_f64(),
                        "rmse": c.linear.rmse,
                        "rel_rmse": c.linear.rel_rmse,
                        "rmse_tone_mapped": c.tone_mapped.rmse,
                        "psnr_tone_mapped": c.tone_mapped.psnr,
                        "heatmap_scale": scale,
                        "coverage_mismatches": c.coverage_mismatches,
                    });
                    let ok = send(RefPass {
                        json: msg.to_string(),
                        reference_png: png(&tone.to_rgb8(&r.image)),
                        heatmap_png: png(&heat),
                    });
                    if !ok {
                        return;
                    }
                    continue;
                }
                (Err(e), _) | (_, Err(e)) => e.to_string(),
            },
            Err(e) => e.to_string(),
        };
        let msg = serde_json::json!({"type": "error", "what": "render", "message": format!("reference: {json}")});
        send(RefPass { json: msg.to_string(), reference_png: Vec::new(), heatmap_png: Vec::new() });
        return;
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn passes_grow_by_four_up_to_the_request() {
        assert_eq!(super::passes(1), vec![1]);
        assert_eq!(super::passes(16), vec![1, 4, 16]);
        assert_eq!(super::passes(36), vec![1, 4, 16, 36]);
    }
}
