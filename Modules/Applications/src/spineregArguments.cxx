/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "spineregArguments.h"
#include "itkSpineRegIO.h"

#include "itkProcessObject.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <memory>
#include <filesystem>
#include <fstream>
#include <cstdio>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <unistd.h>

namespace spinereg
{
Arguments::Arguments(const std::string &              command,
                     const std::vector<OptionSpec> &  specs,
                     const std::vector<std::string> & args)
  : m_Command(command)
{
  for (const auto & s : specs)
  {
    m_Specs.insert_or_assign(s.Name, s);
  }
  for (size_t k = 0; k < args.size(); ++k)
  {
    const std::string & a = args[k];
    if (a.rfind("--", 0) != 0 || a.size() == 2)
    {
      throw UsageError("unexpected argument \"" + a + "\" (options start with --; see spinereg " + command +
                       " --help)");
    }
    std::string name = a.substr(2);
    std::string value;
    bool        inlineValue = false;
    const auto  eq = name.find('=');
    if (eq != std::string::npos)
    {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      inlineValue = true;
    }
    const auto it = m_Specs.find(name);
    if (it == m_Specs.end())
    {
      throw UsageError("unknown option --" + name + " (see spinereg " + command + " --help)");
    }
    const OptionSpec & spec = it->second;
    if (spec.ValueName.empty())
    {
      if (inlineValue)
      {
        throw UsageError("option --" + name + " takes no value");
      }
      value = "1";
    }
    else if (!inlineValue)
    {
      if (k + 1 >= args.size())
      {
        throw UsageError("option --" + name + " needs a value (" + spec.ValueName + ")");
      }
      value = args[++k];
    }
    auto & list = m_Values[name];
    if (!list.empty() && !spec.Repeatable)
    {
      throw UsageError("option --" + name + " given more than once");
    }
    list.push_back(value);
  }
  for (const auto & s : specs)
  {
    if (s.Required && !this->Has(s.Name))
    {
      throw UsageError("missing required option --" + s.Name + " " + s.ValueName + " (see spinereg " + command +
                       " --help)");
    }
  }
}

bool
Arguments::Has(const std::string & name) const
{
  return m_Values.count(name) > 0;
}

std::string
Arguments::Get(const std::string & name) const
{
  const auto it = m_Values.find(name);
  if (it == m_Values.end())
  {
    throw UsageError("missing option --" + name);
  }
  return it->second.front();
}

std::string
Arguments::Get(const std::string & name, const std::string & fallback) const
{
  return this->Has(name) ? this->Get(name) : fallback;
}

std::vector<std::string>
Arguments::GetAll(const std::string & name) const
{
  const auto it = m_Values.find(name);
  return it == m_Values.end() ? std::vector<std::string>{} : it->second;
}

double
ParseDouble(const std::string & text, const std::string & what)
{
  size_t used = 0;
  double v = 0.0;
  try
  {
    v = std::stod(text, &used);
  }
  catch (...)
  {
    used = 0;
  }
  if (used == 0 || used != text.size() || !std::isfinite(v))
  {
    throw UsageError(what + " must be a finite number, not \"" + text + "\"");
  }
  return v;
}

std::vector<double>
ParseNumbers(const std::string & text, size_t n, const std::string & what)
{
  std::string t = text;
  for (auto & c : t)
  {
    if (c == ',' || c == 'x' || c == 'X')
    {
      c = ' ';
    }
  }
  std::istringstream  in(t);
  std::vector<double> out;
  std::string         tok;
  while (in >> tok)
  {
    out.push_back(ParseDouble(tok, what));
  }
  if (out.size() != n)
  {
    throw UsageError(what + " needs " + std::to_string(n) + " numbers, got \"" + text + "\"");
  }
  return out;
}

void
Arguments::RejectOptionsFor(const std::string & helpPrefix, const std::string & where) const
{
  for (const auto & given : m_Values)
  {
    const auto spec = m_Specs.find(given.first);
    if (spec != m_Specs.end() && spec->second.Help.rfind(helpPrefix, 0) == 0)
    {
      throw UsageError("--" + given.first + " applies to " + where + " only");
    }
  }
}

double
Arguments::GetDouble(const std::string & name, double fallback) const
{
  return this->Has(name) ? ParseDouble(this->Get(name), "--" + name) : fallback;
}

double
Arguments::GetDouble(const std::string & name) const
{
  return ParseDouble(this->Get(name), "--" + name);
}

double
Arguments::GetDoubleInRange(const std::string & name, double fallback, double lo, double hi) const
{
  const double v = this->GetDouble(name, fallback);
  if (!(v >= lo && v <= hi))
  {
    std::ostringstream m;
    m << "--" << name << " must be in [" << lo << ", " << hi << "], not " << v;
    throw UsageError(m.str());
  }
  return v;
}

long
Arguments::GetInt(const std::string & name, long fallback) const
{
  if (!this->Has(name))
  {
    return fallback;
  }
  const std::string t = this->Get(name);
  size_t            used = 0;
  long              v = 0;
  try
  {
    v = std::stol(t, &used);
  }
  catch (...)
  {
    used = 0;
  }
  if (used == 0 || used != t.size())
  {
    throw UsageError("--" + name + " must be an integer, not \"" + t + "\"");
  }
  return v;
}

std::vector<double>
Arguments::GetNumbers(const std::string & name, size_t n) const
{
  return ParseNumbers(this->Get(name), n, "--" + name);
}

std::vector<double>
Arguments::GetNumbers(const std::string & name, size_t n, const std::vector<double> & fallback) const
{
  return this->Has(name) ? this->GetNumbers(name, n) : fallback;
}

std::string
ParsePoseMeasure(const Arguments & a)
{
  const std::string m = a.Get("pose-measure", "gradient");
  if (m != "gradient" && m != "intensity")
  {
    throw UsageError("--pose-measure must be gradient or intensity, not \"" + m + "\"");
  }
  return m;
}

unsigned
ParseThreads(const Arguments & a)
{
  const long t = a.GetInt("threads", 0);
  if (t < 0 || t > 1024)
  {
    throw UsageError("--threads must be in [0, 1024] (0 = all cores)");
  }
  return static_cast<unsigned>(t);
}

itk::Vector<double, 3>
ParseBeamDirection(const Arguments & a)
{
  const auto             d = a.GetNumbers("beam-direction", 3);
  itk::Vector<double, 3> beam;
  for (unsigned k = 0; k < 3; ++k)
  {
    beam[k] = d[k];
  }
  if (!(beam.GetNorm() > 1e-9))
  {
    throw UsageError("--beam-direction must be a non-zero vector");
  }
  beam.Normalize();
  return beam;
}

// ------------------------------------------------------------ progress

namespace
{
bool g_Quiet = false;
bool g_LineOpen = false; // a progress line without its newline is on stderr
} // namespace

void
EndProgressLine()
{
  if (g_LineOpen)
  {
    std::fprintf(stderr, "\r\033[K");
    std::fflush(stderr);
    g_LineOpen = false;
  }
}

void
SetQuiet(bool quiet)
{
  g_Quiet = quiet;
}

bool
ProgressLinesWanted()
{
  return !g_Quiet && ::isatty(2) != 0;
}

itk::spinereg::RegistrationProgressCallback
TerminalProgress(const std::string & command, const std::string & prefix)
{
  if (!ProgressLinesWanted())
  {
    return {};
  }
  auto last = std::make_shared<std::chrono::steady_clock::time_point>();
  return [command, prefix, last](const itk::spinereg::RegistrationProgress & p) {
    const auto now = std::chrono::steady_clock::now();
    if (now - *last < std::chrono::milliseconds(200))
    {
      return;
    }
    *last = now;
    std::ostringstream line;
    line << "spinereg " << command << ": " << prefix << p.Stage << "  " << p.Evaluations << " evaluations  best "
         << std::setprecision(5) << p.BestValue;
    if (p.Fraction > 0.0)
    {
      line << "  " << static_cast<int>(100.0 * p.Fraction) << " %";
    }
    line << "  " << std::fixed << std::setprecision(1) << p.Seconds << " s";
    std::fprintf(stderr, "\r\033[K%s", line.str().c_str());
    std::fflush(stderr);
    g_LineOpen = true;
  };
}

ProgressPrinter::ProgressPrinter()
  : m_Terminal(ProgressLinesWanted())
{}

void
ProgressPrinter::SetStage(const std::string & command, const std::string & stage)
{
  if (m_Open)
  {
    this->Done();
  }
  m_Command = command;
  m_Stage = stage;
  m_Start = std::chrono::steady_clock::now();
}

void
ProgressPrinter::Execute(itk::Object * caller, const itk::EventObject & event)
{
  this->Execute(static_cast<const itk::Object *>(caller), event);
}

void
ProgressPrinter::Execute(const itk::Object * caller, const itk::EventObject & event)
{
  if (!itk::ProgressEvent().CheckEvent(&event))
  {
    return;
  }
  const auto * po = dynamic_cast<const itk::ProcessObject *>(caller);
  if (po)
  {
    this->Report(po->GetProgress());
  }
}

void
ProgressPrinter::Report(double fraction)
{
  fraction = std::max(0.0, std::min(1.0, fraction));
  const int percent = static_cast<int>(std::floor(fraction * 100.0 + 1e-9));
  if (m_Terminal)
  {
    std::fprintf(stderr,
                 "\rspinereg %s: %s %3d%%  %.1f s",
                 m_Command.c_str(),
                 m_Stage.c_str(),
                 percent,
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - m_Start).count());
    std::fflush(stderr);
    m_Open = true;
    g_LineOpen = true;
  }
}

void
ProgressPrinter::Done(const std::string & detail)
{
  if (m_Terminal)
  {
    std::fprintf(stderr,
                 "\rspinereg %s: %s done%s%s\n",
                 m_Command.c_str(),
                 m_Stage.c_str(),
                 detail.empty() ? "" : ": ",
                 detail.c_str());
  }
  std::fflush(stderr);
  m_Open = false;
  g_LineOpen = false;
}

void
PrintStatus(const std::string & command, const std::string & message)
{
  EndProgressLine();
  std::cout << "spinereg " << command << ": " << message << std::endl;
}

OptionSpec
SeriesOptionSpec()
{
  return {
    "series",
    "UID",
    "with a DICOM folder as the CT: the series to read (its SeriesInstanceUID or a unique prefix of the identifier "
    "printed)",
    false,
    false,
    "the series with the most slices"
  };
}

itk::Image<float, 3>::Pointer
ReadCTArgument(const Arguments & a, const std::string & option, bool checkValues)
{
  itk::spinereg::DICOMSeriesInfo info;
  const std::string              file = a.Get(option);
  auto ct = itk::spinereg::ReadImage<itk::Image<float, 3>>(file, "CT", a.Get("series", ""), &info);
  itk::spinereg::CheckImageIsUsable(ct.GetPointer(), "CT \"" + file + "\"", checkValues);
  if (info.NumberOfSlices > 0)
  {
    std::ostringstream m;
    m << "CT: DICOM series " << info.SeriesIdentifier;
    if (!info.Description.empty())
    {
      m << " \"" << info.Description << "\"";
    }
    m << ", " << info.NumberOfSlices << " slices " << info.SliceSpacing << " mm apart";
    if (info.NumberOfSeries > 1)
    {
      m << " (the " << (a.Has("series") ? "one --series names" : "largest") << " of " << info.NumberOfSeries
        << " series in the folder" << (a.Has("series") ? "" : "; --series picks another") << ")";
    }
    PrintStatus(a.Command(), m.str());
  }
  else if (a.Has("series"))
  {
    throw UsageError("--series needs a DICOM folder as --" + option);
  }
  return ct;
}

void
CheckOutputLocations(const Arguments & a, const std::vector<std::string> & options)
{
  for (const auto & option : options)
  {
    if (!a.Has(option))
    {
      continue;
    }
    const std::string     file = a.Get(option);
    std::filesystem::path folder = std::filesystem::path(file).parent_path();
    if (folder.empty())
    {
      folder = ".";
    }
    std::error_code ec;
    if (!std::filesystem::is_directory(folder, ec))
    {
      throw UsageError("--" + option + " " + file + ": the folder \"" + folder.string() + "\" does not exist");
    }
    if (std::filesystem::is_directory(file, ec))
    {
      throw UsageError("--" + option + " " + file + ": is a folder, a file name is needed");
    }
    const std::string probe = itk::spinereg::TemporarySiblingName(file);
    std::ofstream     out(probe);
    if (!out)
    {
      throw UsageError("--" + option + " " + file + ": cannot create a file in \"" + folder.string() + "\"");
    }
    out.close();
    std::remove(probe.c_str());
  }
}

void
WriteOutputsOrNone(const std::vector<OutputWriter> & outputs)
{
  for (size_t k = 0; k < outputs.size(); ++k)
  {
    try
    {
      outputs[k].second(outputs[k].first);
    }
    catch (...)
    {
      for (size_t j = 0; j < k; ++j)
      {
        std::remove(outputs[j].first.c_str());
      }
      throw;
    }
  }
}

itk::XRayViewGeometry
ReadView(const std::string & fileName)
{
  return itk::XRayViewGeometry::ReadJSON(fileName);
}

void
WriteReportJSON(const std::string & fileName, const RegistrationReport & r)
{
  nlohmann::json j;
  j["metric_initial"] = r.MetricInitial;
  j["metric_final"] = r.MetricFinal;
  j["evaluations"] = r.Evaluations;
  j["seconds"] = r.Seconds;
  j["converged"] = r.Converged;
  j["stop_reason"] = r.StopReason;
  j["history"] = nlohmann::json::array();
  for (const auto & h : r.History)
  {
    j["history"].push_back({ h.first, h.second });
  }
  j["history_stage_starts"] = r.HistoryStageStarts;
  for (const auto & [k, v] : r.Extra)
  {
    j[k] = v;
  }
  for (const auto & [k, v] : r.ExtraText)
  {
    j[k] = v;
  }
  itk::spinereg::WriteTextFileAtomic(fileName, j.dump(2) + "\n");
}

} // namespace spinereg
