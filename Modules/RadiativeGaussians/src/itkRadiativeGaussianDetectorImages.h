/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkRadiativeGaussianDetectorImages_h
#define itkRadiativeGaussianDetectorImages_h

// Private to SpineRegRadiativeGaussians: the detector-side image operations
// of PriorRefinementGaussianPredictor (line integrals, the region of interest,
// the background basis, pixel differences), defined in
// itkRadiativeGaussianDetectorImages.cxx.
#include "itkRadiativeGaussianSet.h"
#include "itkSpineRegTypes.h"
#include "itkXRayViewGeometry.h"

#include <array>
#include <vector>

namespace itk
{
namespace radiative_gaussian_detail
{
struct Rect
{
  int I0, I1, J0, J1;
  int
  Width() const
  {
    return I1 - I0 + 1;
  }
  int
  Height() const
  {
    return J1 - J0 + 1;
  }
};

// The set with sigma^2 + b^2 on every axis (adds b^2 I to each covariance).
RadiativeGaussianSet
Blurred(const RadiativeGaussianSet & set, double b);

spinereg::ProjectionImageType::Pointer
ToLineIntegral(const spinereg::ProjectionImageType * image, const XRayViewGeometry & view);

Rect
ProjectBox(const XRayViewGeometry & view, const std::array<double, 3> & lo, const std::array<double, 3> & hi);

// Orthonormal (over the ROI) basis of the quadratic polynomials in the pixel
// coordinates: the smooth background (soft tissue, scatter, heel effect) that
// the losses ignore by projecting it out.
std::vector<std::vector<double>>
BackgroundBasis(const std::vector<unsigned char> & mask, int nu, const Rect & r);

// v - Q Q^T v (on the mask; Q is zero outside it).
template <typename T>
void
ProjectOut(const std::vector<std::vector<double>> & Q, std::vector<T> & v)
{
  for (const auto & q : Q)
  {
    double d = 0;
    for (size_t k = 0; k < v.size(); ++k)
    {
      d += q[k] * v[k];
    }
    for (size_t k = 0; k < v.size(); ++k)
    {
      v[k] = static_cast<T>(v[k] - d * q[k]);
    }
  }
}

// Forward pixel differences of an image inside a rectangle: dx(i, j) =
// x(i + 1, j) - x(i, j) where both lie in it (masks mx, my), 0 elsewhere.
template <typename T>
void
PixelDifferences(const T *                    x,
                 int                          nu,
                 const Rect &                 r,
                 std::vector<float> &         dx,
                 std::vector<float> &         dy,
                 std::vector<unsigned char> * mx = nullptr,
                 std::vector<unsigned char> * my = nullptr)
{
  for (int j = r.J0; j <= r.J1; ++j)
  {
    for (int i = r.I0; i <= r.I1; ++i)
    {
      const size_t k = static_cast<size_t>(j) * nu + i;
      if (i < r.I1)
      {
        dx[k] = static_cast<float>(x[k + 1] - x[k]);
        if (mx)
        {
          (*mx)[k] = 1;
        }
      }
      if (j < r.J1)
      {
        dy[k] = static_cast<float>(x[k + nu] - x[k]);
        if (my)
        {
          (*my)[k] = 1;
        }
      }
    }
  }
}

// The adjoint of PixelDifferences: adds D^T (gx, gy) times `scale` to u.
void
AddPixelDifferencesAdjoint(const std::vector<double> & gx,
                           const std::vector<double> & gy,
                           int                         nu,
                           const Rect &                r,
                           double                      scale,
                           float *                     u);
} // namespace radiative_gaussian_detail
} // namespace itk

#endif
