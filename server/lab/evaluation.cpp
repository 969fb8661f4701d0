#include "server/lab/evaluation.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>

#include "server/store/log_reader.hpp"
#include "server/store/run_params.hpp"
#include "server/store/store.hpp"

namespace crowddrone::server {

namespace {

std::string encode_crowd(const std::vector<sim::BotKind>& kinds) {
  std::string out;
  for (std::size_t i = 0; i < kinds.size();) {
    std::size_t j = i;
    while (j < kinds.size() && kinds[j] == kinds[i]) ++j;
    out += (out.empty() ? "" : ",") + std::string(sim::to_string(kinds[i])) + ":" +
           std::to_string(j - i);
    i = j;
  }
  return out;
}

struct Job {
  std::string scenario, aggregator, crowd;
  int repeat;
  std::uint64_t seed;
  std::optional<double> point;
};

constexpr std::string_view human_prefix = "human.";

}  // namespace

Sweep parse_sweep(const std::string& text) {
  const std::size_t eq = text.find('=');
  Sweep sweep{text.substr(0, std::min(eq, text.size())), {}};
  const bool malicious = sweep.parameter == "malicious";
  const sim::HumanParameter* human =
      sweep.parameter.rfind(human_prefix, 0) == 0
          ? sim::find_human_parameter(std::string_view(sweep.parameter).substr(human_prefix.size()))
          : nullptr;
  if (eq == std::string::npos || (!malicious && human == nullptr)) {
    std::string valid;
    for (const sim::HumanParameter& p : sim::human_parameters())
      valid += ", human." + std::string(p.name);
    throw std::invalid_argument(
        "--sweep: expected malicious=F,F,... (fractions 0..1) or human.NAME=V,V,... (a human "
        "model parameter: " +
        valid.substr(2) + "), got '" + text + "'");
  }
  std::stringstream in(text.substr(eq + 1));
  std::string item;
  while (std::getline(in, item, ',')) {
    std::size_t used = 0;
    double v = -1;
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    const double lo = malicious ? 0 : human->lo, hi = malicious ? 1 : human->hi;
    if (used != item.size() || item.empty() || !(v >= lo && v <= hi)) {
      std::ostringstream why;
      why << "--sweep: bad " << (malicious ? "fraction" : "value") << " '" << item << "' (expected "
          << lo << ".." << hi << (malicious ? "" : " for " + sweep.parameter) << ")";
      throw std::invalid_argument(why.str());
    }
    if (sweep.parameter == "human.sees_drone" && v != 0 && v != 1)
      throw std::invalid_argument("--sweep: bad value '" + item +
                                  "' (expected 0 or 1 for human.sees_drone)");
    if (std::find(sweep.values.begin(), sweep.values.end(), v) != sweep.values.end())
      throw std::invalid_argument("--sweep: value '" + item + "' given twice");
    sweep.values.push_back(v);
  }
  if (sweep.values.empty()) throw std::invalid_argument("--sweep: no values given");
  return sweep;
}

std::string check_sweep(const Sweep& sweep, const sim::HumanModel& base) {
  for (double v : sweep.values)
    if (std::string why = sim::validate(swept_model(base, sweep.parameter, v)); !why.empty()) {
      std::ostringstream out;
      out << "--sweep " << sweep.parameter << "=" << v << ": " << why;
      return out.str();
    }
  return {};
}

sim::HumanModel swept_model(const sim::HumanModel& base, const std::string& parameter,
                            std::optional<double> value) {
  sim::HumanModel m = base;
  if (value && parameter.rfind(human_prefix, 0) == 0)
    sim::set_human_parameter(m, std::string_view(parameter).substr(human_prefix.size()), *value);
  return m;
}

std::string sweep_crowd(const std::string& crowd, double fraction, bool flooder) {
  std::vector<sim::BotKind> kinds = sim::parse_crowd(crowd);
  const auto k =
      static_cast<std::size_t>(std::lround(fraction * static_cast<double>(kinds.size())));
  for (std::size_t i = 0; i < k && i < kinds.size(); ++i)
    kinds[kinds.size() - 1 - i] = sim::BotKind::malicious;
  if (flooder) kinds.push_back(sim::BotKind::flooder);
  return encode_crowd(kinds);
}

std::vector<EvalRun> evaluate(const EvalSpec& spec, const std::filesystem::path& config_dir,
                              const std::filesystem::path& db,
                              const std::function<void(int, int, double)>& progress) {
  { Store schema(db); }  // create or migrate it now; its writer thread ends here, before fork()
  const std::vector<std::string> names =
      spec.scenarios.empty() ? sim::scenario_names(config_dir) : spec.scenarios;
  if (names.empty())
    throw std::runtime_error("evaluate: no scenarios under " + (config_dir / "scenarios").string());
  std::vector<sim::Scenario> scenarios;
  scenarios.reserve(names.size());
  for (const std::string& name : names) scenarios.push_back(sim::find_scenario(name, config_dir));
  std::vector<std::optional<double>> points = {std::nullopt};
  const std::string swept = spec.sweep ? spec.sweep->parameter : "";
  if (spec.sweep) points.assign(spec.sweep->values.begin(), spec.sweep->values.end());
  const sim::CrowdSpec crowd = sim::parse_crowd_spec(spec.crowd);  // the model file, read once
  if (spec.sweep)  // every point a valid model, before any run starts
    if (std::string why = check_sweep(*spec.sweep, crowd.human); !why.empty())
      throw std::invalid_argument(why);
  std::vector<Job> jobs;
  for (std::optional<double> f : points)
    for (const std::string& s : names)
      for (int r = 0; r < spec.repeats; ++r)
        for (const std::string& a : spec.aggregators)
          jobs.push_back(
              {s, a,
               f && swept == "malicious" ? sweep_crowd(spec.crowd, *f, spec.flooder) : spec.crowd,
               r, spec.seed + static_cast<std::uint64_t>(r), f});  // paired: seed per repeat
  const std::size_t total = jobs.size();
  std::vector<EvalRun> runs(total);

  // The runs go to `jobs` worker processes (ODE keeps global state, so
  // threads would not be deterministic); each logs to the same database and
  // reports "index run_id wall_s" lines on a pipe.
  const int workers = std::max(1, std::min<int>(spec.jobs, static_cast<int>(total)));
  std::vector<pid_t> pids;
  std::vector<FILE*> pipes;
  for (int w = 0; w < workers; ++w) {
    int fd[2];
    if (pipe(fd) != 0) throw std::runtime_error("cannot create a pipe");
    const pid_t pid = fork();
    if (pid < 0) throw std::runtime_error("cannot fork");
    if (pid == 0) {
      close(fd[0]);
      int code = 0;
      try {
        Store mine(db);
        for (std::size_t i = static_cast<std::size_t>(w); i < total;
             i += static_cast<std::size_t>(workers)) {
          const Job& j = jobs[i];
          const auto sc = static_cast<std::size_t>(
              std::find(names.begin(), names.end(), j.scenario) - names.begin());
          sim::SimulationSpec s = spec.base;
          s.aggregator = j.aggregator;
          s.crowd = sim::parse_crowd(j.crowd);
          s.human = swept_model(crowd.human, swept, j.point);
          s.duration_s = spec.duration_s;
          s.arena.seed = j.seed;
          RunParams params{s.params, s.arena, j.crowd, {{"repeat", j.repeat}}};
          if (j.point) {
            params.extra["sweep"] = {{"parameter", swept}, {"value", *j.point}};
            if (swept == "malicious") params.extra["malicious"] = *j.point;
          }
          if (std::find(s.crowd.begin(), s.crowd.end(), sim::BotKind::human) != s.crowd.end())
            params.extra["human"] = sim::values_json(s.human);
          const std::int64_t id = mine.begin_run({j.scenario, j.aggregator, encode(params),
                                                  static_cast<std::int64_t>(j.seed), "simulated"});
          for (std::size_t m = 0; m < s.crowd.size(); ++m)
            mine.worker(id, static_cast<std::int64_t>(m), "bot-" + std::to_string(m),
                        std::string(sim::to_string(s.crowd[m])), 0.0);
          StoreObserver rec(mine, id);
          const auto t0 = std::chrono::steady_clock::now();
          const sim::SimulationResult r = sim::simulate(scenarios[sc], s, &rec);
          mine.end_run(id, r.simulated_s,
                       r.finished ? rows::RunOutcome::goal : rows::RunOutcome::completed);
          if (!mine.flush()) throw std::runtime_error(mine.stats().last_error);
          const double wall =
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
          dprintf(fd[1], "%zu %lld %.6f\n", i, static_cast<long long>(id), wall);
        }
      } catch (const std::exception& e) {
        std::fprintf(stderr, "evaluate: worker %d: %s\n", w, e.what());
        code = 1;
      }
      close(fd[1]);
      _exit(code);
    }
    close(fd[1]);
    pids.push_back(pid);
    pipes.push_back(fdopen(fd[0], "r"));
  }
  const auto start = std::chrono::steady_clock::now();
  std::size_t done = 0;
  // Read the workers' lines as they come (round robin over blocking reads is
  // fine: each worker's next line is at most one run away).
  std::vector<bool> open(pipes.size(), true);
  while (std::find(open.begin(), open.end(), true) != open.end()) {
    for (std::size_t w = 0; w < pipes.size(); ++w) {
      if (!open[w]) continue;
      std::size_t i = 0;
      long long id = 0;
      double wall = 0;
      if (std::fscanf(pipes[w], "%zu %lld %lf", &i, &id, &wall) != 3) {
        open[w] = false;
        continue;
      }
      const Job& j = jobs[i];
      runs[i] = {j.scenario, j.aggregator, j.crowd, j.repeat, j.seed, swept,
                 j.point,    id,           wall,    {},       {}};
      ++done;
      if (progress)
        progress(static_cast<int>(done), static_cast<int>(total),
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    }
  }
  bool failed = false;
  for (std::size_t w = 0; w < pids.size(); ++w) {
    fclose(pipes[w]);
    int status = 0;
    waitpid(pids[w], &status, 0);
    failed = failed || !WIFEXITED(status) || WEXITSTATUS(status) != 0;
  }
  if (failed || done != total)
    throw std::runtime_error("evaluate: " + std::to_string(total - done) + " of " +
                             std::to_string(total) + " runs failed");

  // Metrics from the stored logs: the same numbers `report` computes later.
  for (EvalRun& r : runs) {
    StoredRun s = load_run(db, r.run_id);
    const auto sc =
        static_cast<std::size_t>(std::find(names.begin(), names.end(), r.scenario) - names.begin());
    r.metrics = sim::compute_metrics(scenarios[sc], spec.base.arena.hold_s, s.duration_s, s.log);
    if (r.repeat == 0) r.log = std::move(s.log);
  }
  return runs;
}

}  // namespace crowddrone::server
