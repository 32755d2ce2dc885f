/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// The `spinereg` command line (see docs/cli.md). Every command prints a
// one-line error and exits non-zero on bad input: status 2 for a usage
// mistake, 1 for anything that went wrong while running.
#include "spineregArguments.h"

#include "itkMacro.h"
#include "itkSpineRegIO.h"
#include "nifti1_io.h"
#include "itkObject.h"

#include <algorithm>
#include <iostream>

namespace
{
std::string
oneLine(std::string s)
{
  std::replace(s.begin(), s.end(), '\n', ' ');
  while (!s.empty() && s.back() == ' ')
  {
    s.pop_back();
  }
  return s;
}

void
printOverview(const spinereg::CommandList & commands)
{
  std::cout << "usage: spinereg <command> [options]   (spinereg <command> --help for its options)\n\n"
            << "Registration of a preoperative spine CT to intraoperative X-ray, ultrasound and\n"
            << "biplanar-Gaussian reconstructions. Commands:\n";
  for (const auto & c : commands)
  {
    std::cout << "  " << c.Name << std::string(c.Name.size() < 18 ? 18 - c.Name.size() : 1, ' ') << c.Synopsis << "\n";
  }
}

void
printHelp(const spinereg::Command & c)
{
  std::cout << "usage: spinereg " << c.Name;
  for (const auto & o : c.Options)
  {
    if (o.Hidden)
    {
      continue;
    }
    std::string s = "--" + o.Name + (o.ValueName.empty() ? "" : " " + o.ValueName);
    std::cout << " " << (o.Required ? s : "[" + s + "]");
  }
  std::cout << "\n\n" << c.Synopsis << "\n";
  if (!c.Description.empty())
  {
    std::cout << "\n" << c.Description << "\n";
  }
  std::cout << "\noptions:\n";
  for (const auto & o : c.Options)
  {
    if (o.Hidden)
    {
      continue;
    }
    std::string s = "  --" + o.Name + (o.ValueName.empty() ? "" : " " + o.ValueName);
    std::cout << s << std::string(s.size() < 28 ? 28 - s.size() : 1, ' ') << o.Help;
    if (!o.Default.empty())
    {
      std::cout << " (default: " << o.Default << ")";
    }
    if (o.Repeatable)
    {
      std::cout << " (repeatable)";
    }
    std::cout << "\n";
  }
  std::cout << "  --quiet" << std::string(21, ' ')
            << "no progress lines (they appear on stderr only when it is a terminal)\n";
}
} // namespace

int
main(int argc, char * argv[])
{
  // Problems are reported as one-line errors; ITK's multi-line warnings are
  // not the command line's voice.
  itk::Object::GlobalWarningDisplayOff();
  nifti_set_debug_level(0); // libnifti's own stderr lines: its failures reach the user as our one line

  spinereg::CommandList commands;
  spinereg::AddPhantomCommands(commands);
  spinereg::AddProjectionCommands(commands);
  spinereg::AddRegisterCommands(commands);
  spinereg::AddEvaluateCommand(commands);
  spinereg::AddGeometryCommands(commands);
  spinereg::AddDemoCommand(commands);

  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h" || std::string(argv[1]) == "help")
  {
    printOverview(commands);
    return argc < 2 ? 2 : 0;
  }
  if (std::string(argv[1]) == "--version")
  {
    std::cout << "spinereg 0.1.0 (ITK " << ITK_VERSION_STRING << ")" << std::endl;
    return 0;
  }
  const std::string name = argv[1];
  const auto        it =
    std::find_if(commands.begin(), commands.end(), [&](const spinereg::Command & c) { return c.Name == name; });
  if (it == commands.end())
  {
    std::cerr << "spinereg: error: unknown command \"" << name << "\" (spinereg --help lists them)" << std::endl;
    return 2;
  }
  std::vector<std::string> args(argv + 2, argv + argc);
  // --quiet, which every command takes: no progress lines.
  const auto quiet = std::remove(args.begin(), args.end(), std::string("--quiet"));
  spinereg::SetQuiet(quiet != args.end());
  args.erase(quiet, args.end());
  if (name == "evaluate" && !args.empty() && args[0].rfind("--", 0) != 0)
  {
    // "spinereg evaluate xray --data DIR": the mode word becomes an option.
    args[0] = "--mode-word=" + args[0];
  }
  if (std::find(args.begin(), args.end(), "--help") != args.end() ||
      std::find(args.begin(), args.end(), "-h") != args.end())
  {
    printHelp(*it);
    return 0;
  }
  try
  {
    spinereg::Arguments parsed(name, it->Options, args);
    return it->Run(parsed);
  }
  catch (const spinereg::UsageError & e)
  {
    spinereg::EndProgressLine();
    std::cerr << "spinereg " << name << ": error: " << oneLine(e.what()) << std::endl;
    return 2;
  }
  catch (const itk::ExceptionObject & e)
  {
    spinereg::EndProgressLine();
    std::cerr << "spinereg " << name << ": error: " << itk::spinereg::OneLineMessage(e.GetDescription()) << std::endl;
    return 1;
  }
  catch (const std::exception & e)
  {
    spinereg::EndProgressLine();
    std::cerr << "spinereg " << name << ": error: " << oneLine(e.what()) << std::endl;
    return 1;
  }
}
