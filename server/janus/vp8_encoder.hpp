// VP8 with libavcodec (Debian's FFmpeg, libvpx inside): the render thread's
// BGR pictures converted to YUV 4:2:0 (libswscale) and encoded with
// zero-latency settings (realtime deadline, no lag in frames, error
// resilient), a keyframe at least every `keyframe_every` frames and on
// request. One encoder per stream, used from one thread.
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <vector>

#include "sim/render.hpp"

namespace crowddrone::server::janus {

struct EncoderError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Vp8Settings {
  int width = 640, height = 480;
  int fps = 30;
  int bitrate_kbps = 600;   ///< the target; libvpx's rate control keeps near it
  int keyframe_every = 60;  ///< frames (2 s at 30 fps)
};

/// One encoded frame: its bytes, and whether it is a keyframe.
struct EncodedFrame {
  std::vector<std::uint8_t> bytes;
  bool key = false;
};

class Vp8Encoder {
 public:
  /// Throws EncoderError when FFmpeg has no VP8 encoder or refuses the settings.
  explicit Vp8Encoder(const Vp8Settings& settings);
  ~Vp8Encoder();
  Vp8Encoder(const Vp8Encoder&) = delete;
  Vp8Encoder& operator=(const Vp8Encoder&) = delete;

  /// Encodes one picture of the configured size (a keyframe when `key`);
  /// with no lag in frames the encoder answers at once. Throws EncoderError.
  EncodedFrame encode(const sim::Image& picture, bool key);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace crowddrone::server::janus
