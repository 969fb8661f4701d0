#include "server/evaluation.hpp"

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

#include "server/log_reader.hpp"
#include "server/statistics.hpp"
#include "server/store.hpp"
#include "sim/charts.hpp"
#include "sim/jpeg.hpp"
#include "sim/top_down.hpp"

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
  double malicious;
};

std::string csv_number(const std::optional<double>& v) {
  if (!v || !std::isfinite(*v)) return "";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", *v);
  return buf;
}

std::string mean_ci(const stats::Summary& s) {
  if (s.n == 0) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.3g ± %.2g", s.mean, s.ci95_half);
  return buf;
}

}  // namespace

std::vector<double> parse_sweep(const std::string& text) {
  const std::string prefix = "malicious=";
  if (text.rfind(prefix, 0) != 0)
    throw std::invalid_argument("--sweep: expected malicious=F,F,... (fractions 0..1), got '" +
                                text + "'");
  std::vector<double> out;
  std::stringstream in(text.substr(prefix.size()));
  std::string item;
  while (std::getline(in, item, ',')) {
    std::size_t used = 0;
    double f = -1;
    try {
      f = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != item.size() || item.empty() || !(f >= 0 && f <= 1))
      throw std::invalid_argument("--sweep: bad fraction '" + item + "' (expected 0..1)");
    out.push_back(f);
  }
  if (out.empty()) throw std::invalid_argument("--sweep: no fractions given");
  return out;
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

const std::vector<MetricInfo>& paper_metrics() {
  static const std::vector<MetricInfo> m = {
      {"time_between_rings_s", "Time between rings", "s",
       [](const sim::Metrics& x) { return x.time_between_rings_s; }},
      {"positional_error_m", "Positional error", "m",
       [](const sim::Metrics& x) { return x.positional_error_m; }},
      {"stationary_s_per_min", "Stationary time", "s per min",
       [](const sim::Metrics& x) { return std::optional<double>(x.stationary_s_per_min); }},
      {"inaction_s_per_min", "Inaction time", "s per min",
       [](const sim::Metrics& x) { return std::optional<double>(x.inaction_s_per_min); }},
      {"input_rate_per_min", "Input rate", "votes per min",
       [](const sim::Metrics& x) { return std::optional<double>(x.input_rate_per_min); }},
      {"reaction_time_s", "Reaction time", "s",
       [](const sim::Metrics& x) { return x.reaction_time_s; }},
  };
  return m;
}

std::vector<EvalRun> evaluate(const EvalSpec& spec, const std::filesystem::path& config_dir,
                              const std::filesystem::path& db,
                              const std::function<void(int, int, double)>& progress) {
  { Store schema(db); }  // create or migrate it now; its writer thread ends here, before fork()
  std::vector<sim::Scenario> scenarios;
  for (const std::string& name : spec.scenarios)
    scenarios.push_back(sim::find_scenario(name, config_dir));
  std::vector<double> points = spec.malicious;
  if (points.empty()) points = {-1};
  std::vector<Job> jobs;
  for (double f : points)
    for (const std::string& s : spec.scenarios)
      for (int r = 0; r < spec.repeats; ++r)
        for (const std::string& a : spec.aggregators)
          jobs.push_back({s, a, f < 0 ? spec.crowd : sweep_crowd(spec.crowd, f, spec.flooder), r,
                          spec.seed + static_cast<std::uint64_t>(r),
                          f});  // paired: seed per repeat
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
              std::find(spec.scenarios.begin(), spec.scenarios.end(), j.scenario) -
              spec.scenarios.begin());
          sim::SimulationSpec s = spec.base;
          s.aggregator = j.aggregator;
          s.crowd = sim::parse_crowd(j.crowd);
          s.duration_s = spec.duration_s;
          s.arena.seed = j.seed;
          const std::int64_t id =
              mine.begin_run({j.scenario, j.aggregator,
                              run_params_json(s.params, s.arena, j.crowd,
                                              "\"repeat\":" + std::to_string(j.repeat) +
                                                  ",\"malicious\":" + std::to_string(j.malicious)),
                              static_cast<std::int64_t>(j.seed), "simulated"});
          for (std::size_t m = 0; m < s.crowd.size(); ++m)
            mine.worker(id, static_cast<std::int64_t>(m), "bot-" + std::to_string(m),
                        std::string(sim::to_string(s.crowd[m])), 0.0);
          StoreObserver rec(mine, id);
          const auto t0 = std::chrono::steady_clock::now();
          const sim::SimulationResult r = sim::simulate(scenarios[sc], s, &rec);
          mine.end_run(id, r.simulated_s, r.finished ? "goal" : "completed");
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
      runs[i] = {j.scenario,  j.aggregator, j.crowd, j.repeat, j.seed,
                 j.malicious, id,           wall,    {},       {}};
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
    const auto sc = static_cast<std::size_t>(
        std::find(spec.scenarios.begin(), spec.scenarios.end(), r.scenario) -
        spec.scenarios.begin());
    r.metrics = sim::compute_metrics(scenarios[sc], spec.base.arena.hold_s, s.duration_s, s.log);
    if (r.repeat == 0) r.log = std::move(s.log);
  }
  return runs;
}

void write_report(const std::vector<EvalRun>& runs, const std::filesystem::path& dir,
                  const std::string& title, const std::filesystem::path& config_dir) {
  std::filesystem::create_directories(dir);
  const auto& metrics = paper_metrics();
  std::vector<std::string> scenarios, aggregators;
  std::vector<double> fractions;
  for (const EvalRun& r : runs) {
    if (std::find(scenarios.begin(), scenarios.end(), r.scenario) == scenarios.end())
      scenarios.push_back(r.scenario);
    if (std::find(aggregators.begin(), aggregators.end(), r.aggregator) == aggregators.end())
      aggregators.push_back(r.aggregator);
    if (std::find(fractions.begin(), fractions.end(), r.malicious) == fractions.end())
      fractions.push_back(r.malicious);
  }
  auto values = [&](const std::string& s, const std::string& a, double f, const MetricInfo& m) {
    std::vector<double> v;
    for (const EvalRun& r : runs)
      if (r.scenario == s && r.aggregator == a && r.malicious == f)
        if (auto x = m.get(r.metrics); x && std::isfinite(*x)) v.push_back(*x);
    return v;
  };

  // runs.csv: one row per run.
  {
    std::ofstream csv(dir / "runs.csv");
    csv << "run_id,scenario,aggregator,crowd,malicious,repeat,seed,wall_s,duration_s,rings_passed,"
           "collisions,goal_reached,time_to_goal_s,votes,voters,input_rate_per_member_per_min,"
           "unique_voters_per_window";
    for (const MetricInfo& m : metrics) csv << "," << m.key;
    csv << "\n";
    for (const EvalRun& r : runs) {
      csv << r.run_id << "," << r.scenario << "," << r.aggregator << ",\"" << r.crowd << "\","
          << (r.malicious < 0 ? "" : csv_number(r.malicious)) << "," << r.repeat << "," << r.seed
          << "," << csv_number(r.wall_s) << "," << csv_number(r.metrics.duration_s) << ","
          << r.metrics.rings_passed << "," << r.metrics.collisions << ","
          << (r.metrics.goal_reached ? 1 : 0) << "," << csv_number(r.metrics.time_to_goal_s) << ","
          << r.metrics.votes << "," << r.metrics.voters << ","
          << csv_number(r.metrics.input_rate_per_member_per_min) << ","
          << csv_number(r.metrics.unique_voters_per_window);
      for (const MetricInfo& m : metrics) csv << "," << csv_number(m.get(r.metrics));
      csv << "\n";
    }
    if (!csv.flush()) throw std::runtime_error((dir / "runs.csv").string() + ": cannot write");
  }

  std::ostringstream md;
  md << "# " << title << "\n\n";
  const std::size_t pairs = aggregators.size() * (aggregators.size() - 1) / 2;
  const double alpha = pairs > 0 ? 0.05 / static_cast<double>(pairs) : 0.05;
  md << "Means with 95% confidence intervals (Student's t) over the repeats; pairwise Welch "
        "t-tests, significant (*) at the Bonferroni-corrected level p < 0.05 / "
     << pairs << " = " << alpha
     << ". `n/a`: the metric does not apply (positional error and "
        "time between rings are figure-of-eight metrics, reaction time a blocked-path one).\n\n";
  for (double f : fractions) {
    for (const std::string& s : scenarios) {
      md << "## " << s;
      if (f >= 0) md << ", malicious fraction " << f;
      md << "\n\n| aggregator |";
      for (const MetricInfo& m : metrics) md << " " << m.title << " (" << m.unit << ") |";
      md << " completed | collisions |\n|---|";
      for (std::size_t i = 0; i < metrics.size() + 2; ++i) md << "---|";
      md << "\n";
      for (const std::string& a : aggregators) {
        md << "| " << a << " |";
        for (const MetricInfo& m : metrics)
          md << " " << mean_ci(stats::summarize(values(s, a, f, m))) << " |";
        int n = 0, goals = 0, rings = 0;
        std::vector<double> coll;
        for (const EvalRun& r : runs)
          if (r.scenario == s && r.aggregator == a && r.malicious == f) {
            ++n;
            goals += r.metrics.goal_reached ? 1 : 0;
            rings += r.metrics.rings_passed;
            coll.push_back(r.metrics.collisions);
          }
        if (s == "dynamic-blocked-path")
          md << " " << goals << "/" << n << " |";
        else
          md << " " << rings << " rings |";
        md << " " << mean_ci(stats::summarize(coll)) << " |\n";
      }
      md << "\nSignificant differences (Welch, p < " << alpha << "):\n\n";
      bool any = false;
      for (const MetricInfo& m : metrics)
        for (std::size_t i = 0; i < aggregators.size(); ++i)
          for (std::size_t j = i + 1; j < aggregators.size(); ++j) {
            const auto x = values(s, aggregators[i], f, m), y = values(s, aggregators[j], f, m);
            if (x.size() < 2 || y.size() < 2) continue;
            const stats::Welch w = stats::welch(x, y);
            if (w.p < alpha) {
              char line[256];
              std::snprintf(line, sizeof line, "- %s: %s %s %s (t = %.2f, df = %.1f, p = %.2g) *\n",
                            m.title, aggregators[i].c_str(),
                            stats::summarize(x).mean < stats::summarize(y).mean ? "<" : ">",
                            aggregators[j].c_str(), w.t, w.df, w.p);
              md << line;
              any = true;
            }
          }
      if (!any) md << "- none\n";
      md << "\n";
    }
  }

  // The sweep: each aggregator against the fraction of malicious members.
  if (fractions.size() > 1) {
    struct Row {
      const char* title;
      const char* scenario;
      const char* file;
      std::function<std::optional<double>(const std::string&, double)> value;
    };
    auto mean_of = [&](const std::string& sc, const std::string& a, double f, const MetricInfo& m) {
      const auto v = values(sc, a, f, m);
      return v.empty() ? std::optional<double>() : std::optional<double>(stats::summarize(v).mean);
    };
    auto completion = [&](const std::string& a, double f) -> std::optional<double> {
      int n = 0, goals = 0;
      for (const EvalRun& r : runs)
        if (r.scenario == "dynamic-blocked-path" && r.aggregator == a && r.malicious == f) {
          ++n;
          goals += r.metrics.goal_reached ? 1 : 0;
        }
      return n > 0 ? std::optional<double>(static_cast<double>(goals) / n) : std::nullopt;
    };
    const std::vector<Row> rows = {
        {"Positional error (m), figure of eight", "figure-of-eight", "sweep_positional_error.png",
         [&](const std::string& a, double f) {
           return mean_of("figure-of-eight", a, f, metrics[1]);
         }},
        {"Time between rings (s), figure of eight", "figure-of-eight",
         "sweep_time_between_rings.png",
         [&](const std::string& a, double f) {
           return mean_of("figure-of-eight", a, f, metrics[0]);
         }},
        {"Completion (share of runs reaching the goal), blocked path", "dynamic-blocked-path",
         "sweep_completion.png", completion},
    };
    md << "## Sweep: malicious fraction\n\n";
    for (const Row& row : rows) {
      if (std::find(scenarios.begin(), scenarios.end(), row.scenario) == scenarios.end()) continue;
      md << "### " << row.title << "\n\n| aggregator |";
      for (double f : fractions) md << " " << f << " |";
      md << "\n|---|";
      for (std::size_t i = 0; i < fractions.size(); ++i) md << "---|";
      md << "\n";
      std::vector<sim::Line> lines;
      for (const std::string& a : aggregators) {
        md << "| " << a << " |";
        sim::Line line{a, {}};
        for (double f : fractions) {
          const auto v = row.value(a, f);
          md << " " << (v ? csv_number(v) : "n/a") << " |";
          line.points.emplace_back(f, v ? *v : std::nan(""));
        }
        md << "\n";
        lines.push_back(std::move(line));
      }
      sim::write_image((dir / row.file).string(),
                       sim::line_chart(row.title, "fraction of malicious members", "", lines));
      md << "\n![" << row.title << "](" << row.file << ")\n\n";
    }
  }

  // Charts: one bar chart per metric (Figure 3), top-down trajectories, and
  // the votes around the first DBP wall (Figure 4).
  md << "## Charts\n\n";
  for (const MetricInfo& m : metrics) {
    for (double f : fractions) {
      std::vector<sim::Bar> bars;
      for (const std::string& s : scenarios)
        for (const std::string& a : aggregators) {
          const stats::Summary sum = stats::summarize(values(s, a, f, m));
          if (sum.n > 0) bars.push_back({s, a, sum.mean, sum.ci95_half});
        }
      if (bars.empty()) continue;
      const std::string name = std::string(m.key) + (f >= 0 ? "_mal" + csv_number(f) : "") + ".png";
      sim::write_image((dir / name).string(), sim::bar_chart(m.title, m.unit, bars));
      md << "![" << m.title << "](" << name << ")\n";
    }
  }
  for (const EvalRun& r : runs) {
    if (r.repeat != 0 || r.log.samples.empty() ||
        (r.malicious >= 0 && r.malicious != fractions.front()))
      continue;
    const sim::Scenario sc = sim::find_scenario(r.scenario, config_dir);
    std::vector<sim::Vec2> trail;
    for (const sim::Sample& x : r.log.samples) trail.push_back(x.position_m.xy());
    sim::Progress p;
    p.walls = sim::walls_along(sc, trail, r.seed);
    sim::Image im;
    sim::TopDownMap(sc, sc.kind == sim::ScenarioKind::figure_of_eight ? 40 : 20)
        .draw(p, trail, sim::TopDownMap::DronePose{trail.back(), r.log.samples.back().yaw_rad}, im);
    const std::string name = "trajectory_" + r.scenario + "_" + r.aggregator + ".png";
    sim::write_image((dir / name).string(), im);
    md << "![" << r.scenario << " " << r.aggregator << "](" << name << ")\n";
    if (sc.kind == sim::ScenarioKind::dynamic_blocked_path)
      for (const sim::Event& e : r.log.events)
        if (e.kind == sim::EventKind::wall_spawned) {
          const std::string tl = "timeline_" + r.aggregator + ".png";
          sim::write_image((dir / tl).string(),
                           sim::timeline(r.aggregator + ": votes and decisions around a wall",
                                         r.log, e.t_s - 4, e.t_s + 6, e.t_s));
          md << "![timeline " << r.aggregator << "](" << tl << ")\n";
          break;
        }
  }
  std::ofstream out(dir / "report.md");
  out << md.str();
  if (!out.flush()) throw std::runtime_error((dir / "report.md").string() + ": cannot write");
}

}  // namespace crowddrone::server
