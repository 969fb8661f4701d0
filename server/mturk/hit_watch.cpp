// The study's HITs as MTurk counts them (hit_watch.hpp).
#include "server/mturk/hit_watch.hpp"

#include <boost/asio/co_spawn.hpp>
#include <boost/asio/detached.hpp>
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <chrono>

namespace crowddrone::server::mturk {
namespace {

double unix_seconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace

std::vector<WatchedHit> open_hits(const std::vector<StoredHit>& hits, double duration_s,
                                  double now) {
  std::vector<WatchedHit> out;
  for (const StoredHit& h : hits) {
    const double until = h.expired_at.value_or(h.expires_at) + duration_s;
    if (until > now) out.push_back({h.hit, h.endpoint, until, std::nullopt});
  }
  return out;
}

struct HitWatch::State {
  Client* client;
  std::filesystem::path db;
  double duration_s, poll_s;
  std::function<void(const std::vector<WatchedHit>&, double)> report;
  spdlog::logger& log;
  std::atomic<bool> stopping{false};
  std::shared_ptr<net::steady_timer> timer;
  std::string last_error;

  State(Client* c, std::filesystem::path d, double dur, double poll,
        std::function<void(const std::vector<WatchedHit>&, double)> r, spdlog::logger& l)
      : client(c), db(std::move(d)), duration_s(dur), poll_s(poll), report(std::move(r)), log(l) {}

  net::awaitable<void> wake() {
    const double began = unix_seconds();
    std::vector<WatchedHit> hits = open_hits(load_hits(db), duration_s, began);
    std::string error;
    if (client != nullptr)
      for (WatchedHit& h : hits) {
        if (h.endpoint != client->endpoint().url) continue;  // counted on another endpoint
        try {
          h.counts = co_await client->get_hit(h.hit);
        } catch (const std::exception& e) {
          error = "GetHIT " + h.hit + ": " + e.what();
        }
      }
    if (error != last_error && !error.empty())
      log.warn("hit watch: {} (its last counts stand; trying again in {} s)", error, poll_s);
    last_error = error;
    report(hits, began);
  }

  static net::awaitable<void> loop(std::shared_ptr<State> self) {
    while (!self->stopping) {
      try {
        co_await self->wake();
      } catch (const std::exception& e) {  // the database could not be read: next wake
        self->log.warn("hit watch: {}", e.what());
      }
      if (self->stopping) break;
      self->timer->expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
          std::chrono::duration<double>(self->poll_s)));
      boost::system::error_code ec;
      co_await self->timer->async_wait(net::redirect_error(net::use_awaitable, ec));
    }
  }
};

HitWatch::HitWatch(Client* client, std::filesystem::path db, double duration_s, double poll_s,
                   std::function<void(const std::vector<WatchedHit>&, double)> report,
                   spdlog::logger& log)
    : state_(std::make_shared<State>(client, std::move(db), duration_s, poll_s, std::move(report),
                                     log)) {}

HitWatch::~HitWatch() { stop(); }

void HitWatch::start(const net::any_io_executor& executor) {
  state_->timer = std::make_shared<net::steady_timer>(executor);
  net::co_spawn(executor, State::loop(state_), net::detached);
}

void HitWatch::stop() {
  if (state_->stopping.exchange(true)) return;
  if (state_->timer) net::post(state_->timer->get_executor(), [s = state_] { s->timer->cancel(); });
}

}  // namespace crowddrone::server::mturk
