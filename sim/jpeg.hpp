// JPEG encoding of rendered frames through OpenCV. The output buffer keeps
// its capacity from frame to frame; one encoder per thread.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "sim/render.hpp"

namespace crowddrone::sim {

class JpegEncoder {
 public:
  /// quality 1..100 (default 80); throws std::invalid_argument outside it.
  explicit JpegEncoder(int quality = 80);

  /// Encodes `image`; the returned bytes stay valid until the next call.
  const std::vector<std::uint8_t>& encode(const Image& image);
  int quality() const { return quality_; }

 private:
  int quality_;
  std::vector<int> params_;
  std::vector<std::uint8_t> out_;
};

/// Scales `image` to width x height into `out` (area averaging: a smaller
/// video level of the same picture).
void resize(const Image& image, int width, int height, Image& out);

/// Writes an image as JPEG or PNG by the file's extension; throws std::runtime_error.
void write_image(const std::string& path, const Image& image, int jpeg_quality = 80);

/// Decodes a JPEG or PNG (for tests and tools); an empty image when it does not decode.
Image decode_image(const std::vector<std::uint8_t>& bytes);

}  // namespace crowddrone::sim
