// Video: a render thread draws the live arena's camera at the configured
// frame rate, encodes it at each quality level some viewer watches (a few
// levels, from the configured size and quality down to half the size at
// quality 35: video_levels) and hands the same immutable buffers to every
// viewer through the FrameHub, with the time the frame was drawn. Each viewer
// sends the newest frame at its own level once the previous one has left its
// socket, and picks its level from the frame rate its line delivers
// (viewer.cpp). With nobody watching the thread draws nothing: it sleeps
// until a viewer comes.
//
// Each encoded frame tells the LiveRun which step's pose it shows, so that
// the time from a vote's arrival to the first frame that follows its
// decision is measured (LiveRun::frame_encoded).
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "server/base/config.hpp"
#include "server/janus/sender.hpp"
#include "server/live/live_run.hpp"

namespace crowddrone::server {

/// The quality levels, best first: a scale of the configured size and a JPEG
/// quality (at most the configured one).
struct VideoLevel {
  double scale = 1;
  int quality = 80;
};
inline constexpr std::size_t video_levels = 4;
inline constexpr std::array<VideoLevel, video_levels> video_level_table = {
    {{1.0, 80}, {0.75, 65}, {0.5, 50}, {0.5, 35}}};

/// One drawn frame: its JPEG at each level someone watched (null at the others).
struct FrameSet {
  std::uint64_t seq = 0;
  double drawn_unix_ms = 0;  ///< when the picture was drawn (the pose it shows)
  std::array<std::shared_ptr<const std::string>, video_levels> jpeg;
  /// The level's JPEG, or the nearest encoded one (a viewer that just changed
  /// level, or the first frame of a new viewer); `level` is set to it.
  const std::shared_ptr<const std::string>& at(std::size_t& level) const;
};
using Frame = std::shared_ptr<const FrameSet>;

/// A viewer: offer() is called from the render thread and must not block;
/// level() is the level it wants now (read from the render thread).
class FrameSink {
 public:
  virtual void offer(const Frame& frame) = 0;
  virtual std::size_t level() const = 0;

 protected:
  ~FrameSink() = default;
};

class FrameHub {
 public:
  void add(const std::weak_ptr<FrameSink>& sink);
  /// Returns at once if a viewer is live, else when one is added, wake() is
  /// called or `timeout` passes; whether a viewer is live.
  bool wait_for_viewer(std::chrono::milliseconds timeout);
  void wake();
  /// Nobody watches: the last frame is dropped, so that the next viewer is
  /// not shown an old one (viewer.cpp sends latest() first).
  void forget_latest();
  /// Offers the frame to every live viewer (after releasing the lock).
  void publish(const Frame& frame);
  Frame latest() const;
  std::size_t viewers() const;
  /// The levels live viewers want (bit k: level k); 1 (the best) when none says.
  unsigned wanted_levels() const;
  /// Live viewers at each level (for /api/health).
  std::array<std::size_t, video_levels> viewers_by_level() const;
  std::uint64_t frames() const { return frames_.load(); }

 private:
  bool any_live() const;  // under mutex_

  mutable std::mutex mutex_;
  std::condition_variable added_;
  bool woken_ = false;
  std::vector<std::weak_ptr<FrameSink>> sinks_;
  Frame latest_;
  std::atomic<std::uint64_t> frames_{0};
};

class VideoPipeline {
 public:
  /// Starts the render thread. If no GL context can be made the pipeline
  /// reports it in error() and publishes nothing; the run goes on. With
  /// `webrtc` (video.transport "webrtc") every frame is drawn and sent to
  /// Janus through it, whether or not an MJPEG viewer watches; it must
  /// outlive the pipeline.
  VideoPipeline(const Config& config, LiveRun& run, FrameHub& hub, janus::Sender* webrtc = nullptr);
  ~VideoPipeline();
  void stop();
  std::string error() const;
  double last_frame_ms() const { return last_frame_ms_.load(); }
  /// Nobody watches: nothing is drawn.
  bool idle() const { return idle_.load(); }
  /// The WebRTC sender's counts (null: MJPEG only).
  std::optional<janus::SenderStats> webrtc() const;

 private:
  void loop();

  Config config_;
  LiveRun& run_;
  FrameHub& hub_;
  janus::Sender* webrtc_;
  std::atomic<bool> stop_{false};
  std::atomic<double> last_frame_ms_{0};
  std::atomic<bool> idle_{false};
  mutable std::mutex error_mutex_;
  std::string error_;
  std::thread thread_;
};

}  // namespace crowddrone::server
