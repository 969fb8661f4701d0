#include "server/live/video.hpp"

#include <pthread.h>

#include <algorithm>
#include <chrono>

#include "server/base/log.hpp"
#include "sim/jpeg.hpp"
#include "sim/render.hpp"

namespace crowddrone::server {

const std::shared_ptr<const std::string>& FrameSet::at(std::size_t& level) const {
  level = std::min(level, video_levels - 1);
  for (std::size_t d = 0; d < video_levels; ++d) {
    if (level + d < video_levels && jpeg[level + d]) return jpeg[level += d];
    if (d <= level && jpeg[level - d]) return jpeg[level -= d];
  }
  return jpeg[level];  // none encoded: null
}

void FrameHub::add(const std::weak_ptr<FrameSink>& sink) {
  {
    std::lock_guard lock(mutex_);
    sinks_.push_back(sink);
  }
  added_.notify_all();
}

bool FrameHub::any_live() const {
  return std::any_of(sinks_.begin(), sinks_.end(),
                     [](const std::weak_ptr<FrameSink>& w) { return !w.expired(); });
}

bool FrameHub::wait_for_viewer(std::chrono::milliseconds timeout) {
  std::unique_lock lock(mutex_);
  added_.wait_for(lock, timeout, [this] { return woken_ || any_live(); });
  woken_ = false;
  return any_live();
}

void FrameHub::wake() {
  {
    std::lock_guard lock(mutex_);
    woken_ = true;
  }
  added_.notify_all();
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

void FrameHub::forget_latest() {
  std::lock_guard lock(mutex_);
  latest_.reset();
}

Frame FrameHub::latest() const {
  std::lock_guard lock(mutex_);
  return latest_;
}

unsigned FrameHub::wanted_levels() const {
  std::lock_guard lock(mutex_);
  unsigned mask = 0;
  for (const auto& w : sinks_)
    if (auto s = w.lock()) mask |= 1U << std::min(s->level(), video_levels - 1);
  return mask == 0 ? 1U : mask;
}

std::array<std::size_t, video_levels> FrameHub::viewers_by_level() const {
  std::lock_guard lock(mutex_);
  std::array<std::size_t, video_levels> n{};
  for (const auto& w : sinks_)
    if (auto s = w.lock()) ++n[std::min(s->level(), video_levels - 1)];
  return n;
}

std::size_t FrameHub::viewers() const {
  std::lock_guard lock(mutex_);
  std::size_t n = 0;
  for (const auto& w : sinks_) n += w.expired() ? 0 : 1;
  return n;
}

VideoPipeline::VideoPipeline(const Config& config, LiveRun& run, FrameHub& hub,
                             janus::Sender* webrtc)
    : config_(config), run_(run), hub_(hub), webrtc_(webrtc) {
  thread_ = std::thread([this] { loop(); });
}

VideoPipeline::~VideoPipeline() { stop(); }

void VideoPipeline::stop() {
  stop_.store(true);
  hub_.wake();
  if (thread_.joinable()) thread_.join();
}

std::optional<janus::SenderStats> VideoPipeline::webrtc() const {
  if (webrtc_ == nullptr) return std::nullopt;
  return webrtc_->stats();
}

std::string VideoPipeline::error() const {
  std::lock_guard lock(error_mutex_);
  return error_;
}

void VideoPipeline::loop() {
  ::pthread_setname_np(::pthread_self(), "crowddrone-draw");  // in top -H and perf
  using Clock = std::chrono::steady_clock;
  std::unique_ptr<sim::Renderer> renderer;
  try {
    renderer =
        sim::make_renderer({config_.video.width, config_.video.height, config_.video.fov_deg});
  } catch (const std::exception& e) {
    log().error("video: cannot render the camera ({}): no frames will be drawn", e.what());
    std::lock_guard lock(error_mutex_);
    error_ = e.what();
    return;
  }
  // One encoder and one scaled image per level (made when first watched).
  std::array<std::unique_ptr<sim::JpegEncoder>, video_levels> encoders;
  std::array<sim::Image, video_levels> scaled;
  sim::Image image;
  std::uint64_t seq = 0;
  const auto period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / config_.video.fps));
  auto next = Clock::now();
  while (!stop_.load()) {
    if (hub_.viewers() == 0 && webrtc_ == nullptr) {
      // Nobody watches: draw nothing, and the votes of the steps passed
      // meanwhile are never seen (no vote-to-frame sample).
      if (!idle_.exchange(true)) hub_.forget_latest();
      run_.frame_skipped(run_.pose().step);
      if (!hub_.wait_for_viewer(std::chrono::milliseconds(200))) continue;
      run_.frame_skipped(run_.pose().step);
      next = Clock::now();
    }
    idle_.store(false);
    const auto t0 = Clock::now();
    // The pose of the latest step (the state's 10 Hz would repeat frames).
    const LivePose pose = run_.pose();
    const std::shared_ptr<const LiveState> st = run_.state();
    try {
      renderer->render(run_.scenario(), st->progress,
                       sim::onboard_camera(pose.position_m, pose.yaw_rad), image);
      auto set = std::make_shared<FrameSet>();
      set->seq = ++seq;
      set->drawn_unix_ms = std::chrono::duration<double, std::milli>(
                               std::chrono::system_clock::now().time_since_epoch())
                               .count();
      // One VP8 encode per frame for every WebRTC viewer (Janus fans it out),
      // before the JPEGs: the video that costs least reaches its viewers first.
      if (webrtc_ != nullptr) webrtc_->send(image, set->drawn_unix_ms, set->seq);
      // With no MJPEG viewer (WebRTC only), no JPEG.
      const unsigned wanted = hub_.viewers() == 0 ? 0U : hub_.wanted_levels();
      if (wanted == 0) hub_.forget_latest();  // the next MJPEG viewer is not shown an old one
      for (std::size_t k = 0; k < video_levels; ++k) {
        if ((wanted & (1U << k)) == 0) continue;
        const VideoLevel& level = video_level_table[k];
        if (!encoders[k])
          encoders[k] = std::make_unique<sim::JpegEncoder>(
              std::min(config_.video.jpeg_quality, level.quality));
        const sim::Image* picture = &image;
        if (level.scale < 1) {
          sim::resize(image, static_cast<int>(image.width * level.scale),
                      static_cast<int>(image.height * level.scale), scaled[k]);
          picture = &scaled[k];
        }
        const std::vector<std::uint8_t>& bytes = encoders[k]->encode(*picture);
        set->jpeg[k] = std::make_shared<const std::string>(bytes.begin(), bytes.end());
      }
      run_.frame_encoded(pose.step, Clock::now());
      if (wanted != 0) hub_.publish(std::move(set));
    } catch (const std::exception& e) {
      bool fresh = false;  // logged once per new failure, not every frame (outside the lock)
      {
        std::lock_guard lock(error_mutex_);
        fresh = error_ != e.what();
        error_ = e.what();
      }
      if (fresh)
        log().error("video: a frame failed ({}); /api/health's video.error keeps it", e.what());
    }
    last_frame_ms_.store(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    next += period;
    if (next < Clock::now()) next = Clock::now();  // behind: skip, never pile up
    std::this_thread::sleep_until(next);
  }
}

}  // namespace crowddrone::server
