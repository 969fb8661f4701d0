// Video: a render thread draws the live arena's camera at the configured
// frame rate, encodes one JPEG per frame and hands the same immutable buffer
// to every viewer through the FrameHub. A viewer that cannot keep up skips
// frames (its sink keeps at most two; latest frame wins).
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "server/live/config.hpp"
#include "server/live/live_run.hpp"

namespace crowddrone::server {

using Frame = std::shared_ptr<const std::string>;

/// A viewer: offer() is called from the render thread and must not block.
class FrameSink {
 public:
  virtual void offer(const Frame& frame) = 0;

 protected:
  ~FrameSink() = default;
};

class FrameHub {
 public:
  void add(const std::weak_ptr<FrameSink>& sink);
  /// Offers the frame to every live viewer (after releasing the lock).
  void publish(const Frame& frame);
  Frame latest() const;
  std::size_t viewers() const;
  std::uint64_t frames() const { return frames_.load(); }

 private:
  mutable std::mutex mutex_;
  std::vector<std::weak_ptr<FrameSink>> sinks_;
  Frame latest_;
  std::atomic<std::uint64_t> frames_{0};
};

class VideoPipeline {
 public:
  /// Starts the render thread. If no GL context can be made the pipeline
  /// reports it in error() and publishes nothing; the run goes on.
  VideoPipeline(const Config& config, const LiveRun& run, FrameHub& hub);
  ~VideoPipeline();
  void stop();
  std::string error() const;
  double last_frame_ms() const { return last_frame_ms_.load(); }

 private:
  void loop();

  Config config_;
  const LiveRun& run_;
  FrameHub& hub_;
  std::atomic<bool> stop_{false};
  std::atomic<double> last_frame_ms_{0};
  mutable std::mutex error_mutex_;
  std::string error_;
  std::thread thread_;
};

}  // namespace crowddrone::server
