#include "sim/jpeg.hpp"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace crowddrone::sim {

namespace {
cv::Mat wrap(const Image& image) {
  // OpenCV reads the caller's buffer in place: no copy.
  return cv::Mat(image.height, image.width, CV_8UC3, const_cast<std::uint8_t*>(image.bgr.data()));
}
}  // namespace

JpegEncoder::JpegEncoder(int quality) : quality_(quality) {
  if (quality < 1 || quality > 100) throw std::invalid_argument("JPEG quality must be 1..100");
  params_ = {cv::IMWRITE_JPEG_QUALITY, quality};
  out_.reserve(std::size_t{256} * 1024);
}

const std::vector<std::uint8_t>& JpegEncoder::encode(const Image& image) {
  if (image.bgr.size() != static_cast<std::size_t>(image.width) * image.height * 3)
    throw std::invalid_argument("image buffer does not match its size");
  if (!cv::imencode(".jpg", wrap(image), out_, params_))
    throw std::runtime_error("JPEG encoding failed");
  return out_;
}

void resize(const Image& image, int width, int height, Image& out) {
  out.width = width;
  out.height = height;
  out.bgr.resize(static_cast<std::size_t>(width) * height * 3);
  cv::Mat dst(height, width, CV_8UC3, out.bgr.data());
  cv::resize(wrap(image), dst, dst.size(), 0, 0, cv::INTER_AREA);
}

void write_image(const std::string& path, const Image& image, int jpeg_quality) {
  const auto dot = path.rfind('.');
  const std::string ext = dot == std::string::npos ? "" : path.substr(dot);
  if (ext != ".jpg" && ext != ".jpeg" && ext != ".png")
    throw std::runtime_error(path + ": the file name must end in .jpg, .jpeg or .png");
  std::vector<int> params;
  if (ext != ".png") params = {cv::IMWRITE_JPEG_QUALITY, jpeg_quality};
  bool ok = false;
  try {
    ok = cv::imwrite(path, wrap(image), params);
  } catch (const cv::Exception&) {
    ok = false;
  }
  if (!ok) throw std::runtime_error(path + ": cannot write the image");
}

Image decode_image(const std::vector<std::uint8_t>& bytes) {
  Image out;
  if (bytes.empty()) return out;
  const cv::Mat m = cv::imdecode(bytes, cv::IMREAD_COLOR);
  if (m.empty()) return out;
  out.width = m.cols;
  out.height = m.rows;
  out.bgr.assign(m.data, m.data + m.total() * 3);
  return out;
}

}  // namespace crowddrone::sim
