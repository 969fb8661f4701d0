// A stream layer under a session's WebSocket that answers a peer's close code
// of 5000 or more with 1002 (protocol error) instead of echoing it.
//
// RFC 6455 (7.4.2) defines no close code past 4999. Beast accepts such a code
// and echoes it in its close reply, from inside its read operation, with no
// hook to change it; the control callback sees the code first
// (`ws.reason()`), and calls `answer_protocol_error()` on this layer, which
// rewrites the code of the next close frame written through it.
// Internal to server/live/: the worker and dashboard sessions use it.
#pragma once

#include <boost/asio/buffer.hpp>
#include <boost/beast/core/role.hpp>
#include <boost/beast/websocket/teardown.hpp>
#include <boost/system/error_code.hpp>
#include <cstddef>
#include <cstdint>
#include <string>
#include <utility>

namespace crowddrone::server {

template <class Next>
class CloseCodeGuard {
 public:
  using executor_type = typename Next::executor_type;
  using next_layer_type = Next;

  template <class... Args>
  explicit CloseCodeGuard(Args&&... args) : next_(std::forward<Args>(args)...) {}

  Next& next_layer() { return next_; }
  const Next& next_layer() const { return next_; }
  executor_type get_executor() { return next_.get_executor(); }

  /// The next close frame written gets the code 1002.
  void answer_protocol_error() { rewrite_ = true; }

  template <class Buffers, class Token>
  auto async_read_some(const Buffers& buffers, Token&& token) {
    return next_.async_read_some(buffers, std::forward<Token>(token));
  }

  template <class Buffers, class Token>
  auto async_write_some(const Buffers& buffers, Token&& token) {
    // Until the close frame comes, a message the writer had begun may still
    // be written: only a whole close frame is rewritten. A server's frames
    // are not masked: 0x88 (FIN, close), the payload's length (2 to 125),
    // then the code in network order.
    const std::size_t size = boost::asio::buffer_size(buffers);
    if (rewrite_ && size >= 4 && size <= 127) {
      frame_.resize(size);
      boost::asio::buffer_copy(boost::asio::buffer(frame_), buffers);
      const auto byte = [&](std::size_t i) { return static_cast<std::uint8_t>(frame_[i]); };
      if (byte(0) == 0x88 && (byte(1) & 0x80) == 0 && byte(1) + 2u == size) {
        rewrite_ = false;
        frame_[2] = static_cast<char>(1002 >> 8);
        frame_[3] = static_cast<char>(1002 & 0xff);
        return next_.async_write_some(boost::asio::const_buffer(frame_.data(), size),
                                      std::forward<Token>(token));
      }
    }
    return next_.async_write_some(buffers, std::forward<Token>(token));
  }

 private:
  Next next_;
  bool rewrite_ = false;
  std::string frame_;  // the rewritten close frame, alive while it is written
};

template <class Next>
void teardown(boost::beast::role_type role, CloseCodeGuard<Next>& stream,
              boost::system::error_code& ec) {
  using boost::beast::websocket::teardown;
  teardown(role, stream.next_layer(), ec);
}

template <class Next, class Handler>
void async_teardown(boost::beast::role_type role, CloseCodeGuard<Next>& stream, Handler&& handler) {
  using boost::beast::websocket::async_teardown;
  async_teardown(role, stream.next_layer(), std::forward<Handler>(handler));
}

}  // namespace crowddrone::server
