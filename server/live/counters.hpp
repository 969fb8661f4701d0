// What the network side counts, for /api/health: atomics, any thread.
#pragma once

#include <atomic>
#include <cstdint>

namespace crowddrone::server {

struct ServerCounters {
  std::atomic<std::int64_t> connections{0};     ///< open now
  std::atomic<std::uint64_t> refused{0};        ///< over the connection limit (503)
  std::atomic<std::uint64_t> accept_errors{0};  ///< accept failed (EMFILE, ...); the loop goes on
  std::atomic<std::uint64_t> bad_requests{0};   ///< unparsable HTTP, no Host (400)
  std::atomic<std::uint64_t> bad_messages{0};   ///< invalid JSON, unknown type, bad vote
  std::atomic<std::uint64_t> messages_dropped{0};  ///< over limits.messages_per_s, unread
  std::atomic<std::uint64_t> closed_bad{0};        ///< WebSockets closed after limits.bad_messages
  std::atomic<std::uint64_t> oversized{0};         ///< WebSocket frames over the limit (1009)
  std::atomic<std::uint64_t> timeouts{0};          ///< requests too slow to arrive
  std::atomic<std::uint64_t> tls_failures{0};      ///< TLS handshakes that failed
  std::atomic<std::uint64_t> ws_sessions{0};       ///< WebSocket workers open now
  std::atomic<std::uint64_t> replies_dropped{0};   ///< replies to a worker that never reads
  std::atomic<std::uint64_t> frames_sent{0};       ///< MJPEG frames written
  std::atomic<std::uint64_t> frames_skipped{0};    ///< dropped for slow viewers
  std::atomic<std::uint64_t> viewers_stalled{0};   ///< viewers dropped after 30 s without reading
  std::atomic<std::uint64_t> video_level_changes{0};  ///< viewers' quality steps
};

}  // namespace crowddrone::server
