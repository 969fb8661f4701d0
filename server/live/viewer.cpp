// One MJPEG viewer: multipart/x-mixed-replace over a plain HTTP response.
// The render thread offers each frame (one immutable JPEG shared by every
// viewer); a viewer keeps at most two (latest frame wins), and one stalled
// for 30 s is dropped, so a slow viewer costs the others nothing. A plain
// viewer is moved to the video io_context (its own thread), so that writing
// frames never waits behind, or delays, a worker's vote.
#include <unistd.h>
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/use_awaitable.hpp>

#include <deque>
#include <optional>

#include "server/live/log.hpp"
#include "server/live/session.hpp"

namespace crowddrone::server {

namespace {

using net::use_awaitable;
using tcp = net::ip::tcp;

template <class Stream>
class Viewer final : public FrameSink, public std::enable_shared_from_this<Viewer<Stream>> {
 public:
  static constexpr std::size_t max_queued = 2;

  Viewer(Stream stream, AddressBook::Slot slot, ServerCounters& counters)
      : stream_(std::move(stream)),
        signal_(stream_.get_executor()),
        slot_(std::move(slot)),
        counters_(counters) {
    signal_.expires_at(net::steady_timer::time_point::max());
  }
  ~Viewer() = default;
  Viewer(const Viewer&) = delete;
  Viewer& operator=(const Viewer&) = delete;

  // From the render thread: queued on the viewer's strand.
  void offer(const Frame& frame) override {
    net::post(stream_.get_executor(),
              [self = this->shared_from_this(), frame] { self->push(frame); });
  }

  net::any_io_executor executor() { return stream_.get_executor(); }
  void count_connection() { counted_.emplace(counters_); }

  // `self` keeps the viewer alive for as long as it runs (on the video
  // thread nothing else holds it).
  net::awaitable<void> run(FrameHub& hub, std::shared_ptr<Viewer> self) {
    const auto keep = std::move(self);
    static const std::string header =
        "HTTP/1.1 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=frame\r\n"
        "Cache-Control: no-cache, no-store\r\nConnection: close\r\n\r\n";
    boost::system::error_code ec;
    beast::get_lowest_layer(stream_).expires_after(std::chrono::seconds(30));
    co_await net::async_write(stream_, net::buffer(header), net::redirect_error(use_awaitable, ec));
    if (!ec) {
      hub.add(this->weak_from_this());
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
      // A viewer stalled this long is dropped.
      beast::get_lowest_layer(stream_).expires_after(std::chrono::seconds(30));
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

  Stream stream_;
  net::steady_timer signal_;  // never expires: the writer's condition variable
  AddressBook::Slot slot_;    // the viewer's place in the video budget
  std::deque<Frame> queue_;
  ServerCounters& counters_;
  std::optional<ConnectionGuard> counted_;
};

net::awaitable<void> nothing() { co_return; }

}  // namespace

// Not a coroutine itself: it hands back the viewer's own (or, once the
// viewer runs on the video thread, one that is done at once).
template <class Stream>
net::awaitable<void> serve_viewer(SessionContext& ctx, Stream stream, AddressBook::Slot slot) {
  if constexpr (!is_tls<Stream>) {
    if (ctx.video != nullptr) {
      // The socket itself moves to the video thread's io_context (a TLS
      // stream cannot: its state is bound to this one).
      tcp::socket& from = stream.socket();
      boost::system::error_code ec;
      const auto protocol = from.local_endpoint(ec).protocol();
      tcp::socket moved(net::make_strand(*ctx.video));
      if (ec) return nothing();
      const auto fd = from.release(ec);
      if (ec) return nothing();
      moved.assign(protocol, fd, ec);
      if (ec) {
        ::close(fd);
        return nothing();
      }
      auto viewer =
          std::make_shared<Viewer<Stream>>(Stream(std::move(moved)), std::move(slot), ctx.counters);
      viewer->count_connection();  // serve_http's count ends when it returns
      net::co_spawn(viewer->executor(), viewer->run(ctx.frames, viewer), LogCompletion{"viewer"});
      return nothing();
    }
  }
  auto viewer = std::make_shared<Viewer<Stream>>(std::move(stream), std::move(slot), ctx.counters);
  return viewer->run(ctx.frames, viewer);
}

template net::awaitable<void> serve_viewer(SessionContext&, PlainStream, AddressBook::Slot);
template net::awaitable<void> serve_viewer(SessionContext&, TlsStream, AddressBook::Slot);

}  // namespace crowddrone::server
