// One MJPEG viewer: multipart/x-mixed-replace over a plain HTTP response.
// The render thread offers each frame (one immutable JPEG shared by every
// viewer); a viewer keeps at most two (latest frame wins), and one stalled
// for 30 s is dropped, so a slow viewer costs the others nothing.
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <deque>

#include "server/live/log.hpp"
#include "server/live/session.hpp"

namespace crowddrone::server {

namespace {

using net::use_awaitable;
using tcp = net::ip::tcp;

class Viewer final : public FrameSink, public std::enable_shared_from_this<Viewer> {
 public:
  static constexpr std::size_t max_queued = 2;

  Viewer(beast::tcp_stream stream, ServerCounters& counters)
      : stream_(std::move(stream)), signal_(stream_.get_executor()), counters_(counters) {
    signal_.expires_at(net::steady_timer::time_point::max());
  }

  // From the render thread: queued on the viewer's strand.
  void offer(const Frame& frame) override {
    net::post(stream_.get_executor(), [self = shared_from_this(), frame] { self->push(frame); });
  }

  net::awaitable<void> run(FrameHub& hub) {
    static const std::string header =
        "HTTP/1.1 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=frame\r\n"
        "Cache-Control: no-cache, no-store\r\nConnection: close\r\n\r\n";
    boost::system::error_code ec;
    stream_.expires_after(std::chrono::seconds(30));
    co_await net::async_write(stream_, net::buffer(header), net::redirect_error(use_awaitable, ec));
    if (!ec) {
      hub.add(weak_from_this());
      if (Frame first = hub.latest()) push(first);
    }
    while (!ec) {
      while (queue_.empty()) {
        boost::system::error_code wait_ec;
        co_await signal_.async_wait(net::redirect_error(use_awaitable, wait_ec));
      }
      const Frame frame = std::move(queue_.front());
      queue_.pop_front();
      const std::string part = "--frame\r\nContent-Type: image/jpeg\r\nContent-Length: " +
                               std::to_string(frame->size()) + "\r\n\r\n";
      const std::array<net::const_buffer, 3> parts = {net::buffer(part), net::buffer(*frame),
                                                      net::buffer("\r\n", 2)};
      stream_.expires_after(std::chrono::seconds(30));  // a viewer stalled this long is dropped
      co_await net::async_write(stream_, parts, net::redirect_error(use_awaitable, ec));
      if (!ec) counters_.frames_sent.fetch_add(1);
    }
    if (ec == beast::error::timeout)
      log().info("viewer: dropped after 30 s without reading");
    else if (!is_ordinary_close(ec))
      log().warn("viewer: {}", ec.message());
  }

 private:
  void push(const Frame& frame) {
    if (queue_.size() >= max_queued) {  // latest wins: drop the oldest
      queue_.pop_front();
      counters_.frames_skipped.fetch_add(1);
    }
    queue_.push_back(frame);
    signal_.cancel();
  }

  beast::tcp_stream stream_;
  net::steady_timer signal_;  // never expires: the writer's condition variable
  std::deque<Frame> queue_;
  ServerCounters& counters_;
};

}  // namespace

net::awaitable<void> serve_viewer(SessionContext& ctx, beast::tcp_stream stream) {
  auto viewer = std::make_shared<Viewer>(std::move(stream), ctx.counters);
  co_await viewer->run(ctx.frames);
}

}  // namespace crowddrone::server
