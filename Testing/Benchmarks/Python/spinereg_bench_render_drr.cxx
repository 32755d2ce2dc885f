/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// The C++ side of bench_drr.py: the time of RenderDRR (the call behind
// `spinereg drr` and spinereg.render_drr) on a CT and view read once, best
// and median of N runs, printed as one JSON line.
//
//   spinereg_bench_render_drr CT VIEW.json REPEAT [siddon|trilinear] [THREADS]
#include "itkSpineRegDRR.h"
#include "itkSpineRegIO.h"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <iomanip>
#include <iostream>
#include <numeric>
#include <string>
#include <vector>

int
main(int argc, char * argv[])
{
  if (argc < 4 || argc > 6)
  {
    std::cerr << "usage: " << argv[0] << " CT VIEW.json REPEAT [siddon|trilinear] [THREADS]\n";
    return 2;
  }
  try
  {
    using namespace itk::spinereg;
    const auto ct = ReadImage<CTImageType>(argv[1], "CT");
    const auto view = itk::XRayViewGeometry::ReadJSON(argv[2]);
    const int  repeat = std::atoi(argv[3]);
    if (repeat < 1)
    {
      std::cerr << "REPEAT must be >= 1\n";
      return 2;
    }
    DRROptions options;
    options.Method = DRRMethodFromString(argc > 4 ? argv[4] : "siddon");
    options.NumberOfThreads = argc > 5 ? static_cast<unsigned>(std::atoi(argv[5])) : 0;
    std::vector<double> ms;
    double              sum = 0.0; // of the last DRR's pixels: bench_drr.py checks both sides rendered the same
    for (int k = 0; k < repeat; ++k)
    {
      const auto t0 = std::chrono::steady_clock::now();
      const auto drr = RenderDRR(ct, view, nullptr, options);
      ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      const float * p = drr->GetBufferPointer();
      sum = std::accumulate(p, p + drr->GetBufferedRegion().GetNumberOfPixels(), 0.0);
    }
    std::sort(ms.begin(), ms.end());
    std::cout << "{\"best_ms\": " << ms.front() << ", \"median_ms\": " << ms[ms.size() / 2]
              << ", \"repeat\": " << repeat << ", \"pixel_sum\": " << std::setprecision(17) << sum << "}" << std::endl;
  }
  catch (const itk::ExceptionObject & e)
  {
    std::cerr << "spinereg_bench_render_drr: " << e.GetDescription() << "\n";
    return 1;
  }
  return 0;
}
