#include "tests/aggregators/reference.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace crowddrone::ref {

namespace {

bool near(double a, double b) {
  return std::fabs(a - b) <= 1e-9 * std::max(std::fabs(a), std::fabs(b));
}

// Eq. 8: phi(theta) = <linear ranking over (fwd, none, back), angular over (left, none, right)>.
struct Rankings {
  double linear[3];
  double angular[3];
};
Rankings phi(Action a) {
  switch (a) {
    case Action::forward: return {{3, 2, 1}, {1, 2, 1}};
    case Action::backward: return {{1, 2, 3}, {1, 2, 1}};
    case Action::left: return {{1, 2, 1}, {3, 2, 1}};
    case Action::right: return {{1, 2, 1}, {1, 2, 3}};
  }
  throw std::logic_error("action");
}

// One component's winner: +1 for the first candidate, -1 for the third.
int component(const double score[3]) {
  double best = std::max(score[0], std::max(score[1], score[2]));
  bool first = near(score[0], best), third = near(score[2], best);
  if (first && third) return 0;  // divided crowd
  if (first) return 1;           // a motion tied with none wins
  if (third) return -1;
  return 0;
}

// The original code's rank tables for Real-Time Kemeny (lower is preferred),
// over (fwd, none, back) and (left, none, right).
std::array<double, 3> kemeny_linear(Action a) {
  if (a == Action::forward) return {0, 0.9, 2};
  if (a == Action::backward) return {2, 0.9, 0};
  return {2, 1.9, 2};  // a turn: no linear motion
}
std::array<double, 3> kemeny_angular(Action a) {
  if (a == Action::left) return {0, 0.9, 2};
  if (a == Action::right) return {2, 0.9, 0};
  return {2, 1.9, 2};
}

// Kemeny-Young over every member's ranking, by brute force over the 3! strict
// rankings: least summed Kendall tau, then least largest single distance, then
// least largest rank of the top candidate, then the first in lexicographic order.
int kemeny(const std::vector<std::array<double, 3>>& ranks) {
  if (ranks.empty()) return 0;
  std::array<int, 3> perm = {0, 1, 2};
  std::optional<std::array<double, 3>> best;  // {sum, largest tau, largest rank of top}
  int best_top = 1;
  do {
    double sum = 0, largest = 0, cost = 0;
    int top = 0;
    while (perm[top] != 0) ++top;
    for (const auto& r : ranks) {
      int tau = 0;
      for (int i = 0; i < 3; ++i)
        for (int j = i + 1; j < 3; ++j) {
          const bool perm_i_first = perm[i] < perm[j], perm_j_first = perm[j] < perm[i];
          const bool r_i_first = r[i] < r[j], r_j_first = r[j] < r[i];
          if ((perm_i_first && r_j_first) || (perm_j_first && r_i_first)) ++tau;
        }
      sum += tau;
      largest = std::max(largest, double(tau));
      cost = std::max(cost, r[top]);
    }
    const std::array<double, 3> key = {sum, largest, cost};
    if (!best || key < *best) {  // lexicographic comparison; equal keeps the earlier
      best = key;
      best_top = top;
    }
  } while (std::next_permutation(perm.begin(), perm.end()));
  return best_top == 0 ? 1 : (best_top == 2 ? -1 : 0);
}

}  // namespace

std::optional<Reference::Kind> Reference::kind_of(std::string_view name) {
  if (name == "mob") return Kind::mob;
  if (name == "leader") return Kind::leader;
  if (name == "majority") return Kind::majority;
  if (name == "borda") return Kind::borda;
  if (name == "weighted-borda") return Kind::weighted_borda;
  if (name == "kemeny") return Kind::kemeny;
  return std::nullopt;
}

bool Reference::has_reference(std::string_view name) { return kind_of(name).has_value(); }

Reference::Reference(std::string_view name, agg::Params p) : p_(p) {
  const std::optional<Kind> k = kind_of(name);
  if (!k)
    throw std::invalid_argument("reference: no naive reference for '" + std::string(name) + "'");
  kind_ = *k;
}

std::optional<double> Reference::weight(MemberId m) const {
  return m < weights_.size() ? weights_[m] : std::nullopt;
}

std::vector<MemberId> Reference::voters_in_order() const {
  std::vector<MemberId> order;
  std::vector<bool> seen(weights_.size(), false);
  for (const Event& e : history_) {
    if (e.leave || seen[e.m]) continue;
    seen[e.m] = true;
    order.push_back(e.m);
  }
  return order;
}

std::vector<bool> Reference::connected() const {
  std::vector<bool> c(weights_.size(), false);
  for (const Event& e : history_) c[e.m] = !e.leave;
  return c;
}

// Eq. 4 within Eq. 5's window: each member's latest vote (since they last
// left), if its time is in (T - d, T].
std::vector<std::optional<Action>> Reference::latest_votes_in_window(double T_s) const {
  std::vector<std::optional<Event>> latest(weights_.size());
  for (const Event& e : history_) {
    if (e.leave)
      latest[e.m].reset();
    else
      latest[e.m] = e;
  }
  std::vector<std::optional<Action>> out(weights_.size());
  for (std::size_t m = 0; m < latest.size(); ++m)
    if (latest[m] && latest[m]->t_s > T_s - p_.window_s && latest[m]->t_s <= T_s)
      out[m] = latest[m]->a;
  return out;
}

std::vector<std::array<int, 4>> Reference::counts_in_window(double T_s) const {
  std::vector<std::array<int, 4>> counts(weights_.size(), {0, 0, 0, 0});
  for (const Event& e : history_) {
    if (e.leave)
      counts[e.m] = {0, 0, 0, 0};
    else if (e.t_s > T_s - p_.window_s && e.t_s <= T_s)
      counts[e.m][agg::index(e.a)] += 1;
  }
  return counts;
}

void Reference::majority_boundary(double T_s) {
  std::vector<MemberId> voters = voters_in_order();
  std::vector<std::optional<Action>> latest = latest_votes_in_window(T_s);
  int votedFor[4] = {0, 0, 0, 0};  // Eq. 5 at T
  for (MemberId u : voters)
    if (latest[u]) votedFor[agg::index(*latest[u])] += 1;
  const int total = votedFor[0] + votedFor[1] + votedFor[2] + votedFor[3];
  for (MemberId u : voters) {
    const std::optional<Action> a = latest[u];
    if (!a) continue;  // no vote in the window: weight kept
    double share = static_cast<double>(votedFor[agg::index(*a)]) / total;
    weights_[u] = p_.alpha * *weights_[u] + (1 - p_.alpha) * share;  // Eq. 6
  }
}

void Reference::leader_boundary(double T_s, std::vector<TimedDecision>& out) {
  std::vector<MemberId> voters = voters_in_order();
  std::vector<bool> connected = this->connected();
  std::vector<std::array<int, 4>> counts = counts_in_window(T_s);
  std::vector<std::vector<double>> unit(weights_.size());
  std::vector<double> crowd(4, 0.0);
  for (MemberId u : voters) {
    const std::array<int, 4>& c = counts[u];
    double len = std::sqrt(double(c[0] * c[0] + c[1] * c[1] + c[2] * c[2] + c[3] * c[3]));
    if (len == 0) continue;
    unit[u] = {c[0] / len, c[1] / len, c[2] / len, c[3] / len};
    for (int k = 0; k < 4; ++k) crowd[k] += unit[u][k];
  }
  double len = std::sqrt(crowd[0] * crowd[0] + crowd[1] * crowd[1] + crowd[2] * crowd[2] +
                         crowd[3] * crowd[3]);
  if (len > 0)
    for (double& c : crowd) c /= len;
  for (MemberId u : voters) {
    if (!connected[u]) continue;
    double agreement = 0;
    if (!unit[u].empty())
      for (int k = 0; k < 4; ++k) agreement += unit[u][k] * crowd[k];
    weights_[u] = p_.alpha * *weights_[u] + (1 - p_.alpha) * agreement;
  }
  // The largest weight among connected members.
  std::optional<double> best;
  for (MemberId u : voters)
    if (connected[u] && (!best || *weights_[u] > *best)) best = weights_[u];
  std::optional<MemberId> elected;
  if (best) {
    if (leader_ && connected[*leader_] && near(*weights_[*leader_], *best)) {
      elected = leader_;  // a tie keeps the incumbent
    } else {
      for (MemberId u : voters) {
        if (connected[u] && near(*weights_[u], *best)) {
          elected = u;  // else the earliest to have voted
          break;
        }
      }
    }
  }
  bool is_new = elected != leader_;
  leader_ = elected;
  if (is_new && leader_) {
    const std::array<int, 4>& c = counts[*leader_];
    if (c[0] + c[1] + c[2] + c[3] > 0) {
      std::optional<Action> latest;
      for (const Event& e : history_)
        if (e.m == *leader_ && !e.leave) latest = e.a;
      out.push_back({T_s, agg::decision_of(*latest)});
    }
  }
}

void Reference::boundary(double T_s, std::vector<TimedDecision>& out) {
  switch (kind_) {
    case Kind::majority:
    case Kind::weighted_borda: majority_boundary(T_s); break;
    case Kind::leader: leader_boundary(T_s, out); break;
    default: break;
  }
}

void Reference::advance(double t_s, std::vector<TimedDecision>& out) {
  while (static_cast<double>(next_boundary_) * p_.window_s <= t_s) {
    boundary(static_cast<double>(next_boundary_) * p_.window_s, out);
    ++next_boundary_;
  }
}

Decision Reference::majority_decision(double t_s, Action counted) const {
  double sum[4] = {0, 0, 0, 0};  // Eq. 7's sums of weights per action
  std::vector<std::optional<Action>> latest = latest_votes_in_window(t_s);
  for (MemberId u : voters_in_order())
    if (latest[u]) sum[agg::index(*latest[u])] += *weights_[u];
  double best = std::max(std::max(sum[0], sum[1]), std::max(sum[2], sum[3]));
  if (near(sum[agg::index(counted)], best)) return agg::decision_of(counted);
  for (Action a : {Action::forward, Action::left, Action::right, Action::backward})
    if (near(sum[agg::index(a)], best)) return agg::decision_of(a);
  throw std::logic_error("no best action");
}

Decision Reference::borda_decision(double t_s) const {
  double linear[3] = {0, 0, 0}, angular[3] = {0, 0, 0};  // Eq. 9
  std::vector<std::optional<Action>> latest = latest_votes_in_window(t_s);
  for (MemberId u : voters_in_order()) {
    const std::optional<Action> a = latest[u];
    if (!a) continue;
    double w = kind_ == Kind::weighted_borda ? *weights_[u] : 1.0;
    Rankings r = phi(*a);
    for (int k = 0; k < 3; ++k) {
      linear[k] += w * r.linear[k];
      angular[k] += w * r.angular[k];
    }
  }
  return {component(linear), component(angular)};  // Eq. 10 per component
}

Decision Reference::kemeny_decision(double t_s) const {
  std::vector<std::array<double, 3>> linear, angular;
  std::vector<std::optional<Action>> latest = latest_votes_in_window(t_s);
  for (MemberId u : voters_in_order()) {
    if (!latest[u]) continue;
    linear.push_back(kemeny_linear(*latest[u]));
    angular.push_back(kemeny_angular(*latest[u]));
  }
  return {kemeny(linear), kemeny(angular)};
}

void Reference::vote(double t_s, MemberId m, Action a, std::vector<TimedDecision>& out) {
  advance(t_s, out);
  history_.push_back({t_s, m, a, false});
  if (weights_.size() <= m) weights_.resize(m + 1);
  if (!weights_[m]) weights_[m] = p_.w0;
  switch (kind_) {
    case Kind::mob: out.push_back({t_s, agg::decision_of(a)}); break;
    case Kind::leader:
      if (leader_ == m) out.push_back({t_s, agg::decision_of(a)});
      break;
    case Kind::majority: out.push_back({t_s, majority_decision(t_s, a)}); break;
    case Kind::borda:
    case Kind::weighted_borda: out.push_back({t_s, borda_decision(t_s)}); break;
    case Kind::kemeny: out.push_back({t_s, kemeny_decision(t_s)}); break;
  }
}

void Reference::leave(double t_s, MemberId m, std::vector<TimedDecision>& out) {
  advance(t_s, out);
  if (weights_.size() <= m) weights_.resize(m + 1);
  history_.push_back({t_s, m, Action::forward, true});
  if (leader_ == m) leader_.reset();
}

}  // namespace crowddrone::ref
