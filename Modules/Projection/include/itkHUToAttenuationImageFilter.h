/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkHUToAttenuationImageFilter_h
#define itkHUToAttenuationImageFilter_h

#include "itkUnaryFunctorImageFilter.h"
#include "itkMath.h"

#include <algorithm>

namespace itk
{
namespace Functor
{
/** \class HUToAttenuation
 * \brief Converts a Hounsfield value to a linear attenuation coefficient.
 *
 * `mu = muWater * (1 + HU / 1000)`, clamped at 0 (so air, -1000 HU, and
 * anything below it give 0). With a window enabled the HU value is first
 * clamped to [WindowMinimum, WindowMaximum] (the window/level crop of the
 * volume-gradient method); the result is still clamped at 0.
 *
 * The unit of mu is the reciprocal of the unit of MuWater: with the default
 * MuWater = 0.02 /mm, mu is in 1/mm and a line integral along a path in mm is
 * unitless.
 *
 * \ingroup SpineRegProjection
 */
template <typename TInput, typename TOutput>
class HUToAttenuation
{
public:
  /** mu = MuWater * (1 + HU/1000), clamped at 0. */
  TOutput
  operator()(const TInput & hu) const
  {
    double h = static_cast<double>(hu);
    if (m_UseWindow)
    {
      h = std::min(std::max(h, m_WindowMinimum), m_WindowMaximum);
    }
    const double mu = m_MuWater * (1.0 + h * 0.001);
    return static_cast<TOutput>(mu > 0.0 ? mu : 0.0);
  }

  bool
  operator==(const HUToAttenuation & other) const
  {
    return Math::ExactlyEquals(m_MuWater, other.m_MuWater) && m_UseWindow == other.m_UseWindow &&
           Math::ExactlyEquals(m_WindowMinimum, other.m_WindowMinimum) &&
           Math::ExactlyEquals(m_WindowMaximum, other.m_WindowMaximum);
  }
  bool
  operator!=(const HUToAttenuation & other) const
  {
    return !(*this == other);
  }

  /** Attenuation of water (default 0.02 /mm). */
  double m_MuWater{ 0.02 };
  /** Whether HU values are clamped to [m_WindowMinimum, m_WindowMaximum] first. */
  bool m_UseWindow{ false };
  /** Lower bound of the HU window (HU). */
  double m_WindowMinimum{ -1000.0 };
  /** Upper bound of the HU window (HU). */
  double m_WindowMaximum{ 3000.0 };
};
} // namespace Functor

/** \class HUToAttenuationImageFilter
 * \brief Converts a CT in Hounsfield units to linear attenuation (mu) voxel-wise.
 *
 * `mu = MuWater * (1 + HU/1000)`, clamped at 0; optionally the HU values are
 * first cropped to a window [WindowMinimum, WindowMaximum] (SetWindow()).
 * Geometry (origin, spacing, direction) is copied from the input.
 *
 * \sa Functor::HUToAttenuation, DRRImageFilter
 * \ingroup SpineRegProjection
 */
template <typename TInputImage, typename TOutputImage = TInputImage>
class ITK_TEMPLATE_EXPORT HUToAttenuationImageFilter
  : public UnaryFunctorImageFilter<
      TInputImage,
      TOutputImage,
      Functor::HUToAttenuation<typename TInputImage::PixelType, typename TOutputImage::PixelType>>
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(HUToAttenuationImageFilter);

  using FunctorType = Functor::HUToAttenuation<typename TInputImage::PixelType, typename TOutputImage::PixelType>;
  using Self = HUToAttenuationImageFilter;
  using Superclass = UnaryFunctorImageFilter<TInputImage, TOutputImage, FunctorType>;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(HUToAttenuationImageFilter, UnaryFunctorImageFilter);

  /** Attenuation of water, in 1/mm (default 0.02). Must be positive and finite. */
  void
  SetMuWater(double muWater)
  {
    if (!(muWater > 0.0) || !std::isfinite(muWater))
    {
      itkExceptionMacro(<< "MuWater must be positive and finite, got " << muWater);
    }
    if (Math::NotExactlyEquals(this->GetFunctor().m_MuWater, muWater))
    {
      this->GetFunctor().m_MuWater = muWater;
      this->Modified();
    }
  }
  double
  GetMuWater() const
  {
    return this->GetFunctor().m_MuWater;
  }

  /** Crop HU values to [minimumHU, maximumHU] before the conversion and
   * enable the window. Throws if minimumHU > maximumHU or either is not finite. */
  void
  SetWindow(double minimumHU, double maximumHU)
  {
    if (!std::isfinite(minimumHU) || !std::isfinite(maximumHU) || minimumHU > maximumHU)
    {
      itkExceptionMacro(<< "invalid HU window [" << minimumHU << ", " << maximumHU << "]");
    }
    FunctorType & f = this->GetFunctor();
    if (!f.m_UseWindow || Math::NotExactlyEquals(f.m_WindowMinimum, minimumHU) ||
        Math::NotExactlyEquals(f.m_WindowMaximum, maximumHU))
    {
      f.m_UseWindow = true;
      f.m_WindowMinimum = minimumHU;
      f.m_WindowMaximum = maximumHU;
      this->Modified();
    }
  }
  /** Disable the HU window (the default). */
  void
  RemoveWindow()
  {
    if (this->GetFunctor().m_UseWindow)
    {
      this->GetFunctor().m_UseWindow = false;
      this->Modified();
    }
  }
  bool
  GetUseWindow() const
  {
    return this->GetFunctor().m_UseWindow;
  }
  double
  GetWindowMinimum() const
  {
    return this->GetFunctor().m_WindowMinimum;
  }
  double
  GetWindowMaximum() const
  {
    return this->GetFunctor().m_WindowMaximum;
  }

protected:
  HUToAttenuationImageFilter() = default;
  ~HUToAttenuationImageFilter() override = default;

  void
  PrintSelf(std::ostream & os, Indent indent) const override
  {
    Superclass::PrintSelf(os, indent);
    const FunctorType & f = this->GetFunctor();
    os << indent << "MuWater: " << f.m_MuWater << std::endl;
    os << indent << "UseWindow: " << f.m_UseWindow << std::endl;
    os << indent << "WindowMinimum: " << f.m_WindowMinimum << std::endl;
    os << indent << "WindowMaximum: " << f.m_WindowMaximum << std::endl;
  }
};
} // namespace itk

#endif
