// SPDX-License-Identifier: GPL-3.0-or-later
#include "experiments/table.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <sstream>

#include "geometry/error.hpp"

namespace slidemap::experiments {
namespace {

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::size_t start = 0;
  for (;;) {
    const std::size_t comma = line.find(',', start);
    out.push_back(line.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

std::vector<double> ranks(const std::vector<double>& v) {
  std::vector<std::size_t> order(v.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return v[a] < v[b]; });
  std::vector<double> r(v.size());
  for (std::size_t i = 0; i < order.size();) {
    std::size_t j = i;
    while (j + 1 < order.size() && v[order[j + 1]] == v[order[i]]) ++j;
    const double mean_rank = 0.5 * double(i + j) + 1.0;
    for (std::size_t k = i; k <= j; ++k) r[order[k]] = mean_rank;
    i = j + 1;
  }
  return r;
}

}  // namespace

std::size_t CsvTable::column(const std::string& name, const std::string& subject) const {
  for (std::size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return i;
  throw Error(subject, "no column '" + name + "'");
}

CsvTable parse_csv(const std::string& text, const std::string& subject) {
  CsvTable t;
  std::istringstream in(text);
  std::string line;
  std::size_t number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    std::vector<std::string> fields = split(line);
    if (t.header.empty()) {
      t.header = std::move(fields);
      continue;
    }
    if (fields.size() != t.header.size())
      throw Error(subject, "line " + std::to_string(number) + ": " + std::to_string(fields.size()) + " fields, the header has " +
                               std::to_string(t.header.size()));
    t.rows.push_back(std::move(fields));
  }
  if (t.header.empty()) throw Error(subject, "empty CSV (no header line)");
  return t;
}

std::string format_csv(const CsvTable& table) {
  std::string out;
  auto line = [&](const std::vector<std::string>& f) {
    for (std::size_t i = 0; i < f.size(); ++i) out += (i ? "," : "") + f[i];
    out += '\n';
  };
  line(table.header);
  for (const auto& r : table.rows) line(r);
  return out;
}

Stats summarize(const std::vector<double>& values) {
  Stats s;
  s.count = values.size();
  if (values.empty()) return s;
  s.mean = std::accumulate(values.begin(), values.end(), 0.0) / double(values.size());
  double ss = 0;
  for (double v : values) ss += (v - s.mean) * (v - s.mean);
  s.std = values.size() > 1 ? std::sqrt(ss / double(values.size() - 1)) : 0.0;
  std::vector<double> sorted = values;
  std::sort(sorted.begin(), sorted.end());
  s.min = sorted.front();
  s.max = sorted.back();
  const std::size_t n = sorted.size();
  s.median = n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
  return s;
}

PairErrors collect_errors(const CsvTable& results, const std::string& value_column,
                          const std::map<std::string, std::string>& keep, const std::string& subject) {
  const std::size_t method = results.column("method", subject), dataset = results.column("dataset", subject),
                    pair = results.column("pair", subject), value = results.column(value_column, subject);
  std::vector<std::pair<std::size_t, std::string>> filters;
  for (const auto& [k, v] : keep) filters.emplace_back(results.column(k, subject), v);
  PairErrors out;
  for (std::size_t r = 0; r < results.rows.size(); ++r) {
    const auto& row = results.rows[r];
    bool ok = true;
    for (const auto& [c, v] : filters) ok = ok && row[c] == v;
    if (!ok || row[value].empty()) continue;
    char* end = nullptr;
    const double x = std::strtod(row[value].c_str(), &end);
    if (end == row[value].c_str() || *end != '\0' || !std::isfinite(x))
      throw Error(subject, "row " + std::to_string(r + 2) + ": " + value_column + " '" + row[value] + "' is not a number");
    out[row[method]][row[dataset] + "/" + row[pair]] = x;
  }
  return out;
}

Table make_table(const PairErrors& errors, const TableSpec& spec) {
  Table t;
  t.title = spec.title;
  auto values_of = [&](const std::string& m) {
    const auto it = errors.find(m);
    return it == errors.end() ? std::map<std::string, double>{} : it->second;
  };
  for (const auto& [m, label] : spec.methods) {
    std::vector<double> v;
    for (const auto& [pair, e] : values_of(m)) v.push_back(e);
    t.rows.push_back({label, summarize(v)});
  }
  for (const auto& d : spec.deltas) {
    const auto a = values_of(d.minuend), b = values_of(d.subtrahend);
    std::vector<double> v;
    for (const auto& [pair, e] : a)
      if (const auto it = b.find(pair); it != b.end()) v.push_back(e - it->second);
    t.rows.push_back({d.label, summarize(v)});
  }
  return t;
}

std::string fixed(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

std::string table_markdown(const Table& table) {
  std::string o;
  if (!table.title.empty()) o += "**" + table.title + "**\n\n";
  o += "| Registration Algorithm | Mean (cm) | Std (cm) | Min (cm) | Max (cm) | Median (cm) | Pairs |\n";
  o += "|---|---|---|---|---|---|---|\n";
  for (const auto& r : table.rows) {
    const Stats& s = r.stats;
    if (s.count == 0) {
      o += "| " + r.label + " | – | – | – | – | – | 0 |\n";
      continue;
    }
    o += "| " + r.label + " | " + fixed(s.mean) + " | " + fixed(s.std) + " | " + fixed(s.min) + " | " + fixed(s.max) + " | " +
         fixed(s.median) + " | " + std::to_string(s.count) + " |\n";
  }
  return o;
}

std::string tables_csv(const std::vector<Table>& tables) {
  std::string o = "table,algorithm,mean_cm,std_cm,min_cm,max_cm,median_cm,pairs\n";
  for (const auto& t : tables)
    for (const auto& r : t.rows) {
      const Stats& s = r.stats;
      o += t.title + "," + r.label + "," + fixed(s.mean, 3) + "," + fixed(s.std, 3) + "," + fixed(s.min, 3) + "," +
           fixed(s.max, 3) + "," + fixed(s.median, 3) + "," + std::to_string(s.count) + "\n";
    }
  return o;
}

double spearman(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size() || a.size() < 3) return 0.0;
  const std::vector<double> ra = ranks(a), rb = ranks(b);
  const double n = double(a.size());
  const double ma = std::accumulate(ra.begin(), ra.end(), 0.0) / n, mb = std::accumulate(rb.begin(), rb.end(), 0.0) / n;
  double sab = 0, saa = 0, sbb = 0;
  for (std::size_t i = 0; i < ra.size(); ++i) {
    sab += (ra[i] - ma) * (rb[i] - mb);
    saa += (ra[i] - ma) * (ra[i] - ma);
    sbb += (rb[i] - mb) * (rb[i] - mb);
  }
  return saa > 0 && sbb > 0 ? sab / std::sqrt(saa * sbb) : 0.0;
}

}  // namespace slidemap::experiments
