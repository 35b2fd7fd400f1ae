//! A Video4Linux2 camera (the rover's USB or FireWire-to-V4L2 cameras), through
//! the kernel's ioctls directly: open, ask for RGB24 (or YUYV, converted) at the
//! configured size, stream into two memory-mapped buffers, take the third frame
//! (the first ones of a freshly started sensor are often dark), stop, unmap and
//! close. The device is opened for each picture, so a camera replugged between two
//! tasks works again.
//!
//! The structs are `linux/videodev2.h`'s, laid out with the C ABI of the target, so
//! the ioctl numbers (which carry the struct sizes) match the kernel on both
//! x86_64 and i686.

use std::ffi::c_void;
use std::os::fd::{AsFd, AsRawFd, OwnedFd};
use std::path::PathBuf;
use std::ptr::NonNull;
use std::time::Duration;

use nix::fcntl::{OFlag, open};
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use nix::sys::mman::{MapFlags, ProtFlags, mmap, munmap};
use nix::sys::stat::Mode;

use super::{Camera, CameraError, Frame};

const CAP_VIDEO_CAPTURE: u32 = 0x0000_0001;
const CAP_STREAMING: u32 = 0x0400_0000;
const CAP_DEVICE_CAPS: u32 = 0x8000_0000;
const BUF_TYPE_VIDEO_CAPTURE: u32 = 1;
const MEMORY_MMAP: u32 = 1;
const FIELD_NONE: u32 = 1;
/// Frames dropped before the one kept.
const SKIP_FRAMES: u32 = 2;
/// Buffers streamed into.
const BUFFERS: u32 = 2;

const fn fourcc(code: &[u8; 4]) -> u32 {
    (code[0] as u32) | ((code[1] as u32) << 8) | ((code[2] as u32) << 16) | ((code[3] as u32) << 24)
}
const PIX_FMT_RGB24: u32 = fourcc(b"RGB3");
const PIX_FMT_YUYV: u32 = fourcc(b"YUYV");

#[repr(C)]
#[derive(Clone, Copy)]
struct Capability {
    driver: [u8; 16],
    card: [u8; 32],
    bus_info: [u8; 32],
    version: u32,
    capabilities: u32,
    device_caps: u32,
    reserved: [u32; 3],
}

#[repr(C)]
#[derive(Clone, Copy)]
struct PixFormat {
    width: u32,
    height: u32,
    pixelformat: u32,
    field: u32,
    bytesperline: u32,
    sizeimage: u32,
    colorspace: u32,
    private: u32,
    flags: u32,
    ycbcr_enc: u32,
    quantization: u32,
    xfer_func: u32,
}

#[repr(C)]
#[derive(Clone, Copy)]
union FormatData {
    pix: PixFormat,
    raw: [u8; 200],
    // The kernel's union holds pointers (struct v4l2_window): pointer alignment.
    _align: [libc_ulong; 0],
}

#[allow(non_camel_case_types)]
type libc_ulong = std::ffi::c_ulong;

#[repr(C)]
#[derive(Clone, Copy)]
struct Format {
    kind: u32,
    fmt: FormatData,
}

#[repr(C)]
#[derive(Clone, Copy, Default)]
struct RequestBuffers {
    count: u32,
    kind: u32,
    memory: u32,
    capabilities: u32,
    flags: u8,
    reserved: [u8; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Default)]
struct Timecode {
    kind: u32,
    flags: u32,
    frames: u8,
    seconds: u8,
    minutes: u8,
    hours: u8,
    userbits: [u8; 4],
}

#[repr(C)]
#[derive(Clone, Copy)]
struct Timeval {
    // `struct timeval` of the C library the target uses.
    seconds: std::ffi::c_long,
    microseconds: std::ffi::c_long,
}

#[repr(C)]
#[derive(Clone, Copy)]
struct Buffer {
    index: u32,
    kind: u32,
    bytesused: u32,
    flags: u32,
    field: u32,
    timestamp: Timeval,
    timecode: Timecode,
    sequence: u32,
    memory: u32,
    // union { __u32 offset; unsigned long userptr; ... }: the offset is its first
    // 32 bits (little-endian x86).
    m: libc_ulong,
    length: u32,
    reserved2: u32,
    request_fd: u32,
}

impl Buffer {
    fn new(index: u32) -> Self {
        Self {
            index,
            kind: BUF_TYPE_VIDEO_CAPTURE,
            bytesused: 0,
            flags: 0,
            field: 0,
            timestamp: Timeval {
                seconds: 0,
                microseconds: 0,
            },
            timecode: Timecode::default(),
            sequence: 0,
            memory: MEMORY_MMAP,
            m: 0,
            length: 0,
            reserved2: 0,
            request_fd: 0,
        }
    }
}

mod ioctls {
    use super::{Buffer, Capability, Format, RequestBuffers};
    nix::ioctl_read!(querycap, b'V', 0, Capability);
    nix::ioctl_readwrite!(s_fmt, b'V', 5, Format);
    nix::ioctl_readwrite!(reqbufs, b'V', 8, RequestBuffers);
    nix::ioctl_readwrite!(querybuf, b'V', 9, Buffer);
    nix::ioctl_readwrite!(qbuf, b'V', 15, Buffer);
    nix::ioctl_readwrite!(dqbuf, b'V', 17, Buffer);
    nix::ioctl_write_ptr!(streamon, b'V', 18, std::ffi::c_int);
    nix::ioctl_write_ptr!(streamoff, b'V', 19, std::ffi::c_int);
}

/// A V4L2 capture device.
#[derive(Debug, Clone)]
pub struct V4l2Camera {
    path: PathBuf,
    width: u32,
    height: u32,
    timeout: Duration,
}

impl V4l2Camera {
    /// The device at `path`, asked for `width x height` frames.
    pub fn new(path: PathBuf, width: u32, height: u32, timeout: Duration) -> Self {
        Self {
            path,
            width,
            height,
            timeout,
        }
    }

    fn fail(&self, what: &str, e: nix::Error) -> CameraError {
        CameraError::Unreachable {
            path: self.path.display().to_string(),
            reason: format!("{what}: {e}"),
        }
    }
}

/// One mapped buffer, unmapped when dropped.
struct Mapped {
    at: NonNull<c_void>,
    len: usize,
}

impl Drop for Mapped {
    fn drop(&mut self) {
        // SAFETY: `at` and `len` are exactly what `mmap` returned and nothing
        // refers to the mapping once its owner is dropped.
        let _ = unsafe { munmap(self.at, self.len) };
    }
}

/// Stops the stream when the capture ends, however it ends.
struct Streaming<'a>(&'a OwnedFd);

impl Drop for Streaming<'_> {
    fn drop(&mut self) {
        let kind = BUF_TYPE_VIDEO_CAPTURE as std::ffi::c_int;
        // SAFETY: a valid fd and a pointer to a live int, as VIDIOC_STREAMOFF takes.
        let _ = unsafe { ioctls::streamoff(self.0.as_raw_fd(), &kind) };
    }
}

impl Camera for V4l2Camera {
    fn capture(&mut self) -> Result<Frame, CameraError> {
        let fd = open(&self.path, OFlag::O_RDWR | OFlag::O_NONBLOCK, Mode::empty())
            .map_err(|e| self.fail("cannot open the device", e))?;
        let raw = fd.as_raw_fd();
        // SAFETY (every ioctl below): `raw` is an open fd for the whole block, and
        // each pointer is to a live, correctly laid out struct of the size the
        // ioctl number encodes; the kernel writes only inside it.
        let mut caps = Capability {
            driver: [0; 16],
            card: [0; 32],
            bus_info: [0; 32],
            version: 0,
            capabilities: 0,
            device_caps: 0,
            reserved: [0; 3],
        };
        unsafe { ioctls::querycap(raw, &mut caps) }
            .map_err(|e| self.fail("not a V4L2 device (VIDIOC_QUERYCAP)", e))?;
        let device = if caps.capabilities & CAP_DEVICE_CAPS != 0 {
            caps.device_caps
        } else {
            caps.capabilities
        };
        if device & CAP_VIDEO_CAPTURE == 0 || device & CAP_STREAMING == 0 {
            return Err(CameraError::Unreachable {
                path: self.path.display().to_string(),
                reason: "the device cannot stream video captures".into(),
            });
        }
        let pixelformat = self.set_format(raw)?;
        let mut request = RequestBuffers {
            count: BUFFERS,
            kind: BUF_TYPE_VIDEO_CAPTURE,
            memory: MEMORY_MMAP,
            ..RequestBuffers::default()
        };
        unsafe { ioctls::reqbufs(raw, &mut request) }
            .map_err(|e| self.fail("cannot get capture buffers", e))?;
        let mut maps = Vec::new();
        for index in 0..request.count.min(BUFFERS) {
            let mut buffer = Buffer::new(index);
            unsafe { ioctls::querybuf(raw, &mut buffer) }
                .map_err(|e| self.fail("cannot query a capture buffer", e))?;
            let len = std::num::NonZeroUsize::new(buffer.length as usize)
                .ok_or_else(|| CameraError::BadFrame("a capture buffer of 0 bytes".into()))?;
            // SAFETY: maps the driver's buffer at the offset it gave, shared, for
            // reading; the mapping lives in `Mapped` and is unmapped on drop.
            let at = unsafe {
                mmap(
                    None,
                    len,
                    ProtFlags::PROT_READ | ProtFlags::PROT_WRITE,
                    MapFlags::MAP_SHARED,
                    fd.as_fd(),
                    (buffer.m & 0xFFFF_FFFF) as nix::libc::off_t,
                )
            }
            .map_err(|e| self.fail("cannot map a capture buffer", e))?;
            maps.push(Mapped { at, len: len.get() });
            unsafe { ioctls::qbuf(raw, &mut buffer) }
                .map_err(|e| self.fail("cannot queue a capture buffer", e))?;
        }
        let kind = BUF_TYPE_VIDEO_CAPTURE as std::ffi::c_int;
        unsafe { ioctls::streamon(raw, &kind) }
            .map_err(|e| self.fail("cannot start streaming", e))?;
        let _streaming = Streaming(&fd);
        for taken in 0..=SKIP_FRAMES {
            let mut fds = [PollFd::new(fd.as_fd(), PollFlags::POLLIN)];
            let ms = u16::try_from(self.timeout.as_millis()).unwrap_or(u16::MAX);
            let ready = poll(&mut fds, PollTimeout::from(ms))
                .map_err(|e| self.fail("waiting for a frame", e))?;
            if ready == 0 {
                return Err(CameraError::Timeout(ms.into()));
            }
            let mut buffer = Buffer::new(0);
            unsafe { ioctls::dqbuf(raw, &mut buffer) }
                .map_err(|e| self.fail("cannot take a frame", e))?;
            let map = maps.get(buffer.index as usize).ok_or_else(|| {
                CameraError::BadFrame("the driver named an unknown buffer".into())
            })?;
            if taken == SKIP_FRAMES {
                let used = (buffer.bytesused as usize).min(map.len);
                // SAFETY: the driver filled `used <= len` bytes of this mapping and
                // handed the buffer to us (dequeued) until it is queued again.
                let bytes =
                    unsafe { std::slice::from_raw_parts(map.at.as_ptr().cast::<u8>(), used) };
                return self.to_frame(pixelformat, bytes);
            }
            unsafe { ioctls::qbuf(raw, &mut buffer) }
                .map_err(|e| self.fail("cannot queue a capture buffer", e))?;
        }
        Err(CameraError::BadFrame("no frame kept".into()))
    }
}

impl V4l2Camera {
    /// Asks for RGB24, then YUYV; returns the format the driver took.
    fn set_format(&self, raw: std::ffi::c_int) -> Result<u32, CameraError> {
        for wanted in [PIX_FMT_RGB24, PIX_FMT_YUYV] {
            let mut format = Format {
                kind: BUF_TYPE_VIDEO_CAPTURE,
                fmt: FormatData { raw: [0; 200] },
            };
            format.fmt.pix = PixFormat {
                width: self.width,
                height: self.height,
                pixelformat: wanted,
                field: FIELD_NONE,
                bytesperline: 0,
                sizeimage: 0,
                colorspace: 0,
                private: 0,
                flags: 0,
                ycbcr_enc: 0,
                quantization: 0,
                xfer_func: 0,
            };
            // SAFETY: see `capture`; the union is read as the variant just written,
            // which the kernel fills in place.
            unsafe { ioctls::s_fmt(raw, &mut format) }
                .map_err(|e| self.fail("cannot set the frame format", e))?;
            let taken = unsafe { format.fmt.pix };
            if taken.pixelformat == wanted {
                if (taken.width, taken.height) != (self.width, self.height) {
                    tracing::warn!(
                        width = taken.width,
                        height = taken.height,
                        "camera: the device gives another frame size than configured"
                    );
                }
                return Ok(wanted);
            }
        }
        Err(CameraError::BadFrame(
            "the device offers neither RGB24 nor YUYV frames".into(),
        ))
    }

    fn to_frame(&self, pixelformat: u32, bytes: &[u8]) -> Result<Frame, CameraError> {
        let (w, h) = (self.width, self.height);
        let pixels = w as usize * h as usize;
        match pixelformat {
            PIX_FMT_RGB24 => Frame::new(w, h, bytes.get(..pixels * 3).unwrap_or(bytes).to_vec()),
            _ => {
                let yuyv = bytes.get(..pixels * 2).ok_or_else(|| {
                    CameraError::BadFrame(format!("{} bytes for a {w}x{h} YUYV frame", bytes.len()))
                })?;
                Frame::new(w, h, yuyv_to_rgb(yuyv))
            }
        }
    }
}

/// YUYV 4:2:2 (BT.601, limited range) to RGB24.
fn yuyv_to_rgb(yuyv: &[u8]) -> Vec<u8> {
    let mut rgb = Vec::with_capacity(yuyv.len() / 2 * 3);
    for quad in yuyv.chunks_exact(4) {
        let (u, v) = (f32::from(quad[1]) - 128.0, f32::from(quad[3]) - 128.0);
        for y in [quad[0], quad[2]] {
            let c = 1.164 * (f32::from(y) - 16.0);
            for value in [c + 1.596 * v, c - 0.392 * u - 0.813 * v, c + 2.017 * u] {
                rgb.push(value.clamp(0.0, 255.0) as u8);
            }
        }
    }
    rgb
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_structs_have_the_kernel_sizes() {
        assert_eq!(std::mem::size_of::<Capability>(), 104);
        assert_eq!(std::mem::size_of::<RequestBuffers>(), 20);
        let pointer = std::mem::size_of::<usize>();
        assert_eq!(
            std::mem::size_of::<Format>(),
            if pointer == 8 { 208 } else { 204 }
        );
        assert_eq!(
            std::mem::size_of::<Buffer>(),
            if pointer == 8 { 88 } else { 68 }
        );
    }

    #[test]
    fn grey_yuyv_is_grey_rgb_and_a_missing_device_is_named() {
        // Y 126 is 1.164 * (126 - 16) = 128 on the full range, no colour.
        assert_eq!(yuyv_to_rgb(&[126, 128, 126, 128]), vec![128; 6]);
        // Full red: Y 82, U 90, V 240.
        let red = yuyv_to_rgb(&[82, 90, 82, 240]);
        assert!(red[0] > 240 && red[1] < 20 && red[2] < 20, "{red:?}");
        let mut camera = V4l2Camera::new(
            "/nonexistent/video9".into(),
            640,
            480,
            Duration::from_millis(100),
        );
        let err = camera.capture().expect_err("no device");
        assert!(err.to_string().contains("/nonexistent/video9"), "{err}");
    }
}
