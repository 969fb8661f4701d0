// The WebRTC side of the video: each drawn picture encoded once (VP8,
// vp8_encoder.hpp) and sent over UDP on loopback to the Janus streaming
// mountpoint's video port as RTP, then one datagram to its data port that
// says which RTP timestamp the frame has and when it was drawn (the page's
// data channel gets it, so that it measures the frame's age as it does for
// MJPEG). A sender report goes to the mountpoint's RTCP port once a second
// from a socket of its own, where Janus sends back its viewers' keyframe
// requests (PLI, FIR): the next frame is then a keyframe. The cost is one
// encode per frame whatever the audience: Janus fans the packets out.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "server/janus/rtp.hpp"
#include "server/janus/vp8_encoder.hpp"

namespace crowddrone::server::janus {

struct SenderSettings {
  std::string host = "127.0.0.1";
  /// More hosts that get every datagram on the same ports: relay Janus
  /// (`crowddrone relay`) whose mountpoint listens there, each serving a share
  /// of the audience. The encode stays one per frame.
  std::vector<std::string> relays;
  int video_port = 0;  ///< the mountpoint's RTP video port
  int data_port = 0;   ///< its data port (0: no frame messages)
  Vp8Settings vp8;
  std::uint8_t payload_type = 100;
  std::size_t mtu = 1200;
};

/// What /api/health shows of the sender.
struct SenderStats {
  std::uint64_t frames = 0, keyframes = 0, packets = 0, bytes = 0, send_errors = 0;
  std::uint64_t keyframe_requests = 0;  ///< PLIs and FIRs Janus passed on from viewers
  double last_encode_ms = 0;
};

class Sender {
 public:
  /// Opens the encoder and the UDP socket. Throws EncoderError or std::runtime_error.
  explicit Sender(const SenderSettings& settings);
  ~Sender();
  Sender(const Sender&) = delete;
  Sender& operator=(const Sender&) = delete;

  /// From the render thread: encodes `picture` and sends it, then its frame
  /// message. A datagram the socket refuses is counted, not thrown.
  void send(const sim::Image& picture, double drawn_unix_ms, std::uint64_t seq);
  /// From any thread: the next frame is a keyframe (a new viewer, a loss).
  void request_keyframe() { keyframe_.store(true); }
  SenderStats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::atomic<bool> keyframe_{true};  // the first frame is one
};

}  // namespace crowddrone::server::janus
