/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg_gw_case --out DIR [--size small|full] [--levels L2-L4] [--seed N]
//                  [--perturb-mm X --perturb-deg Y] [--curvature-change DEG]
// A phantom case for `spinereg evaluate groupwise`: the CT of the natural
// spine and an ultrasound of the spine with per-vertebra perturbations and/or
// a curvature change of DEG per level between CT and ultrasound.
#include "spineregGroupwiseCases.h"

#include <cstdlib>
#include <iostream>

int
main(int argc, char * argv[])
{
  itk::spinereg::PhantomCaseOptions o;
  o.Levels = "L2-L4";
  o.Preset = "full";
  std::string out;
  double      change = 0.0;
  try
  {
    for (int i = 1; i < argc; ++i)
    {
      const std::string k = argv[i];
      auto              next = [&]() -> std::string {
        if (i + 1 >= argc)
        {
          throw std::runtime_error(k + " needs a value");
        }
        return argv[++i];
      };
      if (k == "--out")
        out = next();
      else if (k == "--size")
        o.Preset = next();
      else if (k == "--levels")
        o.Levels = next();
      else if (k == "--seed")
        o.Seed = static_cast<unsigned>(std::stoul(next()));
      else if (k == "--perturb-mm")
        o.PerturbMM = std::stod(next());
      else if (k == "--perturb-deg")
        o.PerturbDegrees = std::stod(next());
      else if (k == "--curvature-change")
        change = std::stod(next());
      else
        throw std::runtime_error("unknown option " + k);
    }
    if (out.empty())
    {
      throw std::runtime_error("--out DIR is required");
    }
    spinereg::WriteCurvatureChangeCase(out, o, change);
  }
  catch (const itk::ExceptionObject & e)
  {
    std::cerr << "spinereg_gw_case: " << e.GetDescription() << std::endl;
    return 1;
  }
  catch (const std::exception & e)
  {
    std::cerr << "spinereg_gw_case: " << e.what() << std::endl;
    return 2;
  }
  std::cout << "spinereg_gw_case: wrote " << out << std::endl;
  return 0;
}
