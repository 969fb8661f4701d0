#include "server/live/video.hpp"

#include <chrono>

#include "sim/jpeg.hpp"
#include "sim/render.hpp"

namespace crowddrone::server {

void FrameHub::add(const std::weak_ptr<FrameSink>& sink) {
  std::lock_guard lock(mutex_);
  sinks_.push_back(sink);
}

void FrameHub::publish(const Frame& frame) {
  std::vector<std::shared_ptr<FrameSink>> live;
  {
    std::lock_guard lock(mutex_);
    latest_ = frame;
    std::erase_if(sinks_, [](const std::weak_ptr<FrameSink>& w) { return w.expired(); });
    live.reserve(sinks_.size());
    for (const auto& w : sinks_)
      if (auto s = w.lock()) live.push_back(std::move(s));
  }
  frames_.fetch_add(1);
  for (const auto& s : live) s->offer(frame);
}

Frame FrameHub::latest() const {
  std::lock_guard lock(mutex_);
  return latest_;
}

std::size_t FrameHub::viewers() const {
  std::lock_guard lock(mutex_);
  std::size_t n = 0;
  for (const auto& w : sinks_) n += w.expired() ? 0 : 1;
  return n;
}

VideoPipeline::VideoPipeline(const Config& config, const LiveRun& run, FrameHub& hub)
    : config_(config), run_(run), hub_(hub) {
  thread_ = std::thread([this] { loop(); });
}

VideoPipeline::~VideoPipeline() { stop(); }

void VideoPipeline::stop() {
  stop_.store(true);
  if (thread_.joinable()) thread_.join();
}

std::string VideoPipeline::error() const {
  std::lock_guard lock(error_mutex_);
  return error_;
}

void VideoPipeline::loop() {
  using Clock = std::chrono::steady_clock;
  std::unique_ptr<sim::Renderer> renderer;
  try {
    renderer =
        sim::make_renderer({config_.video.width, config_.video.height, config_.video.fov_deg});
  } catch (const std::exception& e) {
    std::lock_guard lock(error_mutex_);
    error_ = e.what();
    return;
  }
  sim::JpegEncoder jpeg(config_.video.jpeg_quality);
  sim::Image image;
  const auto period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / config_.video.fps));
  auto next = Clock::now();
  while (!stop_.load()) {
    const auto t0 = Clock::now();
    // The pose of the latest step (the state's 10 Hz would repeat frames).
    const LivePose pose = run_.pose();
    const std::shared_ptr<const LiveState> st = run_.state();
    try {
      renderer->render(run_.scenario(), st->progress,
                       sim::onboard_camera(pose.position_m, pose.yaw_rad), image);
      const std::vector<std::uint8_t>& bytes = jpeg.encode(image);
      hub_.publish(std::make_shared<const std::string>(bytes.begin(), bytes.end()));
    } catch (const std::exception& e) {
      std::lock_guard lock(error_mutex_);
      error_ = e.what();
    }
    last_frame_ms_.store(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    next += period;
    if (next < Clock::now()) next = Clock::now();  // behind: skip, never pile up
    std::this_thread::sleep_until(next);
  }
}

}  // namespace crowddrone::server
