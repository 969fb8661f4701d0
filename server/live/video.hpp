// Video: a render thread draws the live arena's camera at the configured
// frame rate, encodes one JPEG per frame and hands the same immutable buffer
// to every viewer through the FrameHub. A viewer that cannot keep up skips
// frames (its sink keeps at most two; latest frame wins). With nobody
// watching the thread draws nothing: it sleeps until a viewer comes.
//
// Each encoded frame tells the LiveRun which step's pose it shows, so that
// the time from a vote's arrival to the first frame that follows its
// decision is measured (LiveRun::frame_encoded).
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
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
  /// reports it in error() and publishes nothing; the run goes on.
  VideoPipeline(const Config& config, LiveRun& run, FrameHub& hub);
  ~VideoPipeline();
  void stop();
  std::string error() const;
  double last_frame_ms() const { return last_frame_ms_.load(); }
  /// Nobody watches: nothing is drawn.
  bool idle() const { return idle_.load(); }

 private:
  void loop();

  Config config_;
  LiveRun& run_;
  FrameHub& hub_;
  std::atomic<bool> stop_{false};
  std::atomic<double> last_frame_ms_{0};
  std::atomic<bool> idle_{false};
  mutable std::mutex error_mutex_;
  std::string error_;
  std::thread thread_;
};

}  // namespace crowddrone::server
