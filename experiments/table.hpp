// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// The table math of the experiments, pure (no IO): CSV text to rows, per-pair errors to the thesis's
/// table layout (Mean, Std, Min, Max in cm per method, and Delta rows of per-pair differences, thesis
/// Sec. IV.1.1: "the differences between the slide image mean point error and the ICP mean point
/// error for each individual scan"), rendered as Markdown and CSV.
#include <cstddef>
#include <map>
#include <string>
#include <vector>

namespace slidemap::experiments {

/// A CSV file held as text fields: a header and rows of the same width. No quoting: slidemap's
/// experiment files never put commas inside a field.
struct CsvTable {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  /// Index of a column; throws slidemap::Error(subject, "no column 'name'") when it is missing.
  std::size_t column(const std::string& name, const std::string& subject = "csv") const;
};

/// Parses CSV text (first line the header; empty lines skipped). Throws slidemap::Error(subject,
/// "line N: ...") for an empty text or a row whose field count differs from the header's.
CsvTable parse_csv(const std::string& text, const std::string& subject);
std::string format_csv(const CsvTable& table);

/// Statistics of one set of values. std is the sample standard deviation (n - 1; 0 for one value),
/// as a spreadsheet's STDEV, which is what the thesis's tables appear to use.
struct Stats {
  std::size_t count = 0;
  double mean = 0, std = 0, min = 0, max = 0, median = 0;
};
Stats summarize(const std::vector<double>& values);

/// Per method, the error of each pair (cm), keyed by a pair id (e.g. "tunnel/3").
using PairErrors = std::map<std::string, std::map<std::string, double>>;

/// Collects `value_column` of results.csv rows by `method` column and pair id (dataset/pair), keeping
/// rows for which `keep` (column name -> required value, all must match) holds. Throws
/// slidemap::Error(subject, ...) for a missing column or a value that is not a number.
PairErrors collect_errors(const CsvTable& results, const std::string& value_column,
                          const std::map<std::string, std::string>& keep, const std::string& subject);

struct TableSpec {
  std::string title;
  /// (method key in PairErrors, row label), in display order.
  std::vector<std::pair<std::string, std::string>> methods;
  struct Delta {
    std::string minuend, subtrahend, label;  ///< per pair: minuend - subtrahend
  };
  std::vector<Delta> deltas;
};

struct TableRow {
  std::string label;
  Stats stats;
};
struct Table {
  std::string title;
  std::vector<TableRow> rows;
};

/// The thesis's table. A method without values gets a row of count 0. A Delta row uses the pairs both
/// methods have.
Table make_table(const PairErrors& errors, const TableSpec& spec);

/// `| Registration Algorithm | Mean (cm) | Std (cm) | Min (cm) | Max (cm) | Median (cm) | Pairs |`,
/// values with one decimal, as the thesis prints them.
std::string table_markdown(const Table& table);
/// Same columns; several tables go in one CSV with a leading `table` column.
std::string tables_csv(const std::vector<Table>& tables);

/// Spearman's rank correlation of two equally long series (ties get their mean rank); 0 for fewer
/// than 3 values or a constant series.
double spearman(const std::vector<double>& a, const std::vector<double>& b);

/// "12.3" style fixed formatting (no std::format in g++ 12).
std::string fixed(double v, int decimals = 1);

}  // namespace slidemap::experiments
