/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundSimulationKernel.h"

#include <algorithm>
#include <cmath>

namespace itk
{
namespace spinereg
{
LC2EvaluationGrid
MakeLC2EvaluationGrid(const UltrasoundImageType *     us,
                      const UltrasoundMaskImageType * mask,
                      unsigned int                    shrink,
                      const std::string &             what)
{
  if (!us || shrink < 1)
  {
    itkGenericExceptionMacro(<< what << ": no ultrasound volume, or a shrink factor below 1");
  }
  const auto        usRegion = us->GetBufferedRegion();
  const auto        n = usRegion.GetSize();
  const long        s = shrink;
  LC2EvaluationGrid grid;
  for (unsigned d = 0; d < 3; ++d)
  {
    grid.Size[d] = std::max<SizeValueType>(1, n[d] / shrink);
    grid.Spacing[d] = us->GetSpacing()[d] * shrink;
  }
  {
    ContinuousIndex<double, 3> c;
    for (unsigned d = 0; d < 3; ++d)
    {
      c[d] = usRegion.GetIndex()[d] + 0.5 * (s - 1.0);
    }
    us->TransformContinuousIndexToPhysicalPoint(c, grid.Origin);
  }
  const long            e0 = grid.Size[0], e1 = grid.Size[1], e2 = grid.Size[2];
  const SizeValueType   ne = static_cast<SizeValueType>(e0) * e1 * e2;
  const float *         u = us->GetBufferPointer();
  const unsigned char * mk = mask ? mask->GetBufferPointer() : nullptr;
  grid.U.assign(ne, 0.0f);
  grid.Mask.assign(ne, 0);
  const long n0 = n[0], n1 = n[1], n2 = n[2];
  for (long k = 0; k < e2; ++k)
  {
    for (long j = 0; j < e1; ++j)
    {
      for (long i = 0; i < e0; ++i)
      {
        double sum = 0.0;
        long   cnt = 0, all = 0;
        for (long z = k * s; z < std::min<long>(n2, (k + 1) * s); ++z)
        {
          for (long y = j * s; y < std::min<long>(n1, (j + 1) * s); ++y)
          {
            for (long x = i * s; x < std::min<long>(n0, (i + 1) * s); ++x)
            {
              const SizeValueType v = x + n0 * (y + n1 * z);
              ++all;
              if (!mk || mk[v])
              {
                sum += u[v];
                ++cnt;
              }
            }
          }
        }
        const SizeValueType ev = i + e0 * (j + e1 * k);
        if (cnt > 0 && 2 * cnt >= all)
        {
          grid.U[ev] = static_cast<float>(sum / cnt);
          grid.Mask[ev] = 1;
        }
      }
    }
  }
  // Statistics of U over the evaluation mask.
  double sum = 0.0, sum2 = 0.0, cnt = 0.0;
  grid.UMax = -std::numeric_limits<double>::infinity();
  for (SizeValueType v = 0; v < ne; ++v)
  {
    if (grid.Mask[v])
    {
      sum += grid.U[v];
      sum2 += double(grid.U[v]) * grid.U[v];
      cnt += 1.0;
      grid.UMax = std::max(grid.UMax, double(grid.U[v]));
    }
  }
  if (cnt == 0.0)
  {
    itkGenericExceptionMacro(<< what << ": the ultrasound mask selects no voxel");
  }
  grid.UMean = sum / cnt;
  grid.UVariance = sum2 / cnt - grid.UMean * grid.UMean;
  if (!(grid.UVariance > 1e-8 * std::max(1.0, grid.UMean * grid.UMean)))
  {
    itkGenericExceptionMacro(<< what << ": the ultrasound volume has constant intensity (" << grid.UMean
                             << ") in its field of view; LC2 is undefined");
  }
  return grid;
}
} // namespace spinereg
} // namespace itk
