//! The call both Python-overhead benches time: kamino410 capture_0's 42 frames held as
//! numpy holds them (one C-contiguous buffer, frame after frame, lent as a [`FramesRef`]),
//! the codec configured from the manifest as `lumetric decode` and `lumetric.decode`
//! configure it, and [`decode_configured`]: the library path of `lumetric.decode(frames,
//! manifest)`.

use lumetric::capture::configure::{configured_codec, decode_configured, ThresholdOverrides};
use lumetric::capture::load::Capture;
use lumetric::codec::AnyCodec;
use lumetric::frames::{FrameStack, FramesRef};

/// The capture, its configured codec and its frames as one buffer; `None` (said on
/// stderr) without ../shared/data.
pub fn capture() -> Option<(Capture, AnyCodec, Vec<u8>)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/procam-graycode-kamino410/sample_data/capture_0");
    let layout = lumetric::capture::manifest::Layout::OpenCvGrayCode { width: 1024, height: 768 };
    let Ok(cap) = lumetric::capture::load::load_capture(&dir, Some(layout), lumetric::io::ColorPolicy::ToGrey) else {
        eprintln!("{} is absent; nothing measured", dir.display());
        return None;
    };
    let codec = configured_codec(&cap.manifest, &ThresholdOverrides::default(), None).expect("the layout's codec");
    let FrameStack::U8(stack) = &cap.frames else {
        eprintln!("{} holds 16-bit frames, expected kamino410's 8-bit ones", dir.display());
        return None;
    };
    let planes: Vec<u8> = stack.iter().flat_map(|f| f.as_slice().iter().copied()).collect();
    Some((cap, codec, planes))
}

/// One decode of the frames in `planes`, as `lumetric.decode(frames, manifest)` runs it.
pub fn decode(cap: &Capture, codec: &AnyCodec, planes: &[u8]) -> lumetric::codec::Correspondence {
    let (w, h) = cap.frames.size();
    let frames = FramesRef::from_planes_u8(planes, cap.frames.len(), w, h).expect("frames");
    decode_configured(codec, &frames, &cap.kinds, None).expect("decodes").corr
}
