// A dashboard's WebSocket (/ws/admin). A browser cannot put a bearer header
// on a WebSocket, so the token is the first message, within 5 s of the
// upgrade (a round trip and more on a slow line: at 1 s, an operator behind
// 500 ms each way was never let in): a socket that sends nothing by then is
// told so (auth_timeout) and closed (1008). A wrong token is answered with an
// error and closed (1008), and counted against the address like the HTTP
// API's. Until its token is right a socket holds its place in the HTTP budget
// only; then it takes one in the dashboards' (AddressBook: 16 in all, 4 per
// address), or is told too_many_dashboards and closed (1013), so that idle
// sockets that never authenticate cannot keep the real dashboard out. Then
// the dashboard (AdminFeed) says hello and Listener::publish_admin pushes its
// live messages, about 4 a second, through a bounded queue: a dashboard that
// falls behind is sent a fresh hello instead of the backlog. What the page
// sends after the token is ignored (controls go through POST /api/admin/*,
// with the bearer header).
#include <fmt/format.h>
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/beast/websocket.hpp>
#include <deque>

#include "server/base/log.hpp"
#include "server/live/close_code.hpp"
#include "server/live/protocol.hpp"
#include "server/live/session.hpp"

namespace crowddrone::server {

namespace websocket = beast::websocket;
using net::use_awaitable;

template <class Stream>
class AdminSession final : public AdminHandle,
                           public std::enable_shared_from_this<AdminSession<Stream>> {
 public:
  static constexpr std::size_t max_queued = 64;
  static constexpr auto auth_within = std::chrono::seconds(5);
  // A refusal's error and closing handshake, and a token's frame begun in
  // time: this much longer at most, whatever the client does.
  static constexpr auto close_within = std::chrono::seconds(2);

  AdminSession(SessionContext& ctx, Stream stream, AddressBook::Slot slot, std::string address)
      : ws_(std::move(stream)),
        signal_(ws_.get_executor()),
        ctx_(ctx),
        slot_(std::move(slot)),
        address_(std::move(address)) {
    signal_.expires_at(net::steady_timer::time_point::max());
  }
  ~AdminSession() override { ctx_.admins.leave(this); }
  AdminSession(const AdminSession&) = delete;
  AdminSession& operator=(const AdminSession&) = delete;

  // From any thread.
  void push(std::shared_ptr<const std::string> message) override {
    net::post(ws_.get_executor(),
              [self = this->shared_from_this(), m = std::move(message)]() mutable {
                if (self->closed_) return;
                if (self->queue_.size() >= max_queued) {  // behind: start it over
                  // The writer fetches a hello (off the io thread) and puts
                  // it before what is queued from now on.
                  self->queue_.clear();
                  self->behind_ = true;
                  ++self->restarts_;
                }
                self->queue_.push_back(std::move(m));
                self->signal_.cancel();
              });
  }

  // `self` keeps the session alive for as long as it runs.
  net::awaitable<void> run(std::shared_ptr<AdminSession> self, Request req) {
    const auto keep = std::move(self);
    ws_.read_message_max(static_cast<std::size_t>(ctx_.config.server.max_ws_frame_bytes));
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "crowddrone"); }));
    ws_.control_callback([this](websocket::frame_type kind, beast::string_view) {
      if (kind == websocket::frame_type::close && ws_.reason().code >= 5000)
        ws_.next_layer().answer_protocol_error();
    });
    const auto deadline = std::chrono::steady_clock::now() + auth_within;
    beast::get_lowest_layer(ws_).expires_at(deadline + close_within);
    co_await ws_.async_accept(req, use_awaitable);
    if (!co_await sent_by(deadline)) {
      log().info("admin: {} sent no token within {} s", address_, auth_within.count());
      protocol::Error late{
          "auth_timeout",
          fmt::format("no token within {} s: send it as the first message", auth_within.count())};
      co_await refuse(std::move(late), websocket::close_code::policy_error);
      co_return;
    }
    beast::flat_buffer buffer;
    boost::system::error_code ec;
    co_await ws_.async_read(buffer, net::redirect_error(use_awaitable, ec));
    if (ec) {
      log().info("admin: {} sent no token ({})", address_, ec.message());
      co_return;
    }
    const auto parsed =
        protocol::parse_admin_auth(beast::buffers_to_string(buffer.data()), ws_.got_text());
    AdminAuth auth = AdminAuth::wrong;
    if (const auto* m = std::get_if<protocol::AdminAuthMessage>(&parsed))
      auth = ctx_.admin->authorize(m->token, address_);
    if (auth != AdminAuth::ok) {
      protocol::Error refusal =
          auth == AdminAuth::limited
              ? protocol::Error{"too_many_attempts", "too many wrong tokens: try again later"}
              : protocol::Error{"unauthorized", "the admin token is missing or wrong"};
      co_await refuse(std::move(refusal), websocket::close_code::policy_error);
      co_return;
    }
    // Only now a place among the dashboards; the HTTP budget's is given back.
    AddressBook::Taken taken = ctx_.book.take(ConnectionKind::admin, address_);
    if (!taken.slot) {
      const bool address = taken.refusal == AddressBook::Refusal::address;
      const int most = address ? ctx_.book.caps().admins_per_address : ctx_.book.caps().max_admins;
      beast::get_lowest_layer(ws_).expires_after(close_within);
      protocol::Error full{"too_many_dashboards", std::to_string(most) + " dashboards are open" +
                                                      (address ? " from your address" : "") +
                                                      ", the most: close one"};
      co_await refuse(std::move(full), websocket::close_code::try_again_later);
      co_return;
    }
    slot_ = std::move(taken.slot);
    beast::get_lowest_layer(ws_).expires_never();
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    log().info("admin: a dashboard connected from {}", address_);
    // Registered before the hello is built, so that no live message falls
    // between them; those queued before it are older than it (their seq is
    // not above the hello's) and the page drops them.
    ctx_.admins.join(this->shared_from_this());
    std::shared_ptr<const std::string> hello =
        co_await off_io(ctx_, [this] { return ctx_.admin->hello(); });
    queue_.push_front(std::move(hello));
    net::co_spawn(ws_.get_executor(), write_loop(this->shared_from_this()),
                  LogCompletion{"admin write"});
    for (;;) {
      buffer.clear();
      co_await ws_.async_read(buffer, net::redirect_error(use_awaitable, ec));
      if (ec) break;
    }
    if (!is_ordinary_close(ec)) log().info("admin: {}: {}", address_, ec.message());
    log().info("admin: a dashboard left ({})", address_);
    closed_ = true;
    signal_.cancel();
  }

 private:
  // Whether the client has sent something (or closed) by `deadline`. Only
  // the socket is waited on, no WebSocket operation, so that the timer at the
  // deadline cancels nothing but that wait. (A page sends its token after
  // the upgrade's answer, so none of it can wait in the TLS layer unseen.)
  net::awaitable<bool> sent_by(std::chrono::steady_clock::time_point deadline) {
    auto& socket = beast::get_lowest_layer(ws_).socket();
    net::steady_timer timer(ws_.get_executor(), deadline);
    waiting_ = true;
    // Holds the session: the handler may run after this frame has ended.
    timer.async_wait([self = this->shared_from_this()](const boost::system::error_code& e) {
      boost::system::error_code ignored;
      if (!e && self->waiting_) beast::get_lowest_layer(self->ws_).socket().cancel(ignored);
    });
    boost::system::error_code ec;
    co_await socket.async_wait(net::socket_base::wait_read, net::redirect_error(use_awaitable, ec));
    waiting_ = false;
    co_return !ec;
  }

  // Tells the page why (`e`), then closes with `code` and e.code as the
  // reason, within the stream's expiry. (`e` by value: a coroutine's copy.)
  net::awaitable<void> refuse(protocol::Error e, websocket::close_code code) {
    boost::system::error_code ec;
    ws_.text(true);
    co_await ws_.async_write(net::buffer(protocol::encode(e)),
                             net::redirect_error(use_awaitable, ec));
    if (!ec)
      co_await ws_.async_close(websocket::close_reason(code, e.code),
                               net::redirect_error(use_awaitable, ec));
  }

  static net::awaitable<void> write_loop(std::shared_ptr<AdminSession> self) {
    boost::system::error_code ec;
    while (!self->closed_ && !ec) {
      if (self->behind_) {
        // What is queued meanwhile was built before the hello (its seq not
        // above the hello's: the page drops it) or after (the page applies
        // it). Fallen behind again while waiting: another hello.
        const std::uint64_t restart = self->restarts_;
        std::shared_ptr<const std::string> hello;
        try {
          hello = co_await off_io(self->ctx_, [&self] { return self->ctx_.admin->hello(); });
        } catch (const std::exception& e) {
          log().error("admin: no hello for a dashboard behind: {}", e.what());
          hello = nullptr;
        }
        if (!hello) {  // closed (1013): the page reconnects, and is sent a hello then
          co_await self->ws_.async_close(websocket::close_code::try_again_later,
                                         net::redirect_error(use_awaitable, ec));
          break;
        }
        if (self->restarts_ != restart || self->closed_) continue;
        self->queue_.push_front(std::move(hello));
        self->behind_ = false;
        continue;
      }
      if (self->queue_.empty()) {
        boost::system::error_code wait_ec;
        co_await self->signal_.async_wait(net::redirect_error(use_awaitable, wait_ec));
        continue;
      }
      const std::shared_ptr<const std::string> m = std::move(self->queue_.front());
      self->queue_.pop_front();
      self->ws_.text(true);
      co_await self->ws_.async_write(net::buffer(*m), net::redirect_error(use_awaitable, ec));
    }
    if (ec && !is_ordinary_close(ec)) log().debug("admin write: {}", ec.message());
  }

  websocket::stream<CloseCodeGuard<Stream>> ws_;
  net::steady_timer signal_;  // never expires: the writer's condition variable
  SessionContext& ctx_;
  AddressBook::Slot slot_;  // the HTTP budget's place until the token, then the dashboards'
  std::string address_;
  std::deque<std::shared_ptr<const std::string>> queue_;  // strand
  bool closed_ = false;                                   // strand
  bool behind_ = false;         // strand: the queue was full; the writer fetches a new hello
  std::uint64_t restarts_ = 0;  // strand: how many times it was
  bool waiting_ = false;        // strand: sent_by is waiting for the first bytes
};

void publish_to_admins(SessionContext& ctx, const std::shared_ptr<const std::string>& message) {
  ctx.admins.for_each([&message](AdminHandle& s) { s.push(message); });
}

template <class Stream>
net::awaitable<void> serve_admin(SessionContext& ctx, Stream stream, Request req,
                                 AddressBook::Slot slot, std::string client) {
  auto session = std::make_shared<AdminSession<Stream>>(ctx, std::move(stream), std::move(slot),
                                                        std::move(client));
  return session->run(session, std::move(req));
}

template net::awaitable<void> serve_admin(SessionContext&, PlainStream, Request, AddressBook::Slot,
                                          std::string);
template net::awaitable<void> serve_admin(SessionContext&, TlsStream, Request, AddressBook::Slot,
                                          std::string);

}  // namespace crowddrone::server
