// The state broadcast: every worker sent the state at server.state_hz, the
// same buffer for all (serialized once per tick), its own "you" beside it,
// and a ping about every 5 s for the dashboard's latency column; and what the
// listener asks of the open worker sessions (their WorkerInfo, a kick). Only
// the sessions' plain interface (WorkerHandle) is seen here, no Beast stream.
#include <algorithm>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <chrono>

#include "server/live/protocol.hpp"
#include "server/live/session.hpp"

namespace crowddrone::server {

std::vector<WorkerInfo> worker_infos(SessionContext& ctx) {
  std::vector<WorkerInfo> out;
  ctx.workers.for_each([&out](WorkerHandle& s) { out.push_back(s.info()); });
  return out;
}

int close_workers(SessionContext& ctx, const std::function<bool(const WorkerInfo&)>& match,
                  const std::string& message) {
  int closed = 0;
  ctx.workers.for_each([&](WorkerHandle& s) {
    if (!match(s.info())) return;
    ++closed;
    s.close_from_outside("kicked", message);
  });
  return closed;
}

net::awaitable<void> broadcast_state(SessionContext& ctx) {
  constexpr std::size_t slice_size = 200;
  net::steady_timer timer(co_await net::this_coro::executor);
  const auto period = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(1.0 / ctx.config.server.state_hz));
  auto next = std::chrono::steady_clock::now();
  std::vector<std::shared_ptr<WorkerHandle>> live;
  // The dashboard's latency column: every worker pinged about every 5 s.
  const auto ping_ticks = static_cast<std::size_t>(std::max(1.0, 5.0 * ctx.config.server.state_hz));
  std::size_t tick = 0;
  for (;;) {
    next += period;
    timer.expires_at(next);
    co_await timer.async_wait(net::use_awaitable);
    const std::shared_ptr<const LiveState> st = ctx.run.state();
    ctx.workers.snapshot(live);
    // Each session is pinged once every ping_ticks broadcasts, a slice of
    // them at each, so that the pings spread over the period.
    ++tick;
    // One serialization per tick, the same immutable buffer for every worker.
    const auto message = std::make_shared<const std::string>(protocol::encode(st->shared));
    // Handed out in slices spread over the first half of the period: a vote
    // read meanwhile (and its ack) waits behind one slice's writes, not
    // behind a state for every worker.
    const std::size_t slices = (live.size() + slice_size - 1) / slice_size;
    for (std::size_t j = 0; j < slices; ++j) {
      if (j > 0) {
        timer.expires_after(period / static_cast<int>(2 * slices));
        co_await timer.async_wait(net::use_awaitable);
      }
      for (std::size_t i = j * slice_size; i < std::min(live.size(), (j + 1) * slice_size); ++i) {
        const auto& s = live[i];
        const bool ping = (i + tick) % ping_ticks == 0;
        if (!s->wants_state()) {
          if (ping) s->request_ping();
          continue;
        }
        protocol::You you;
        you.id = s->member();
        if (auto m = st->members.find(you.id); m != st->members.end()) {
          you.last_vote = m->second.last_vote;
          you.weight = protocol::you_weight(m->second.weight);
        }
        you.leader = st->shared.leader == you.id;
        s->send_state(message, you, ping);
      }
    }
  }
}

}  // namespace crowddrone::server
