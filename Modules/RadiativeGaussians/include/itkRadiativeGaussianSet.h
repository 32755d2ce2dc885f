/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkRadiativeGaussianSet_h
#define itkRadiativeGaussianSet_h

#include "SpineRegRadiativeGaussiansExport.h"
#include "itkSpineRegTypes.h"

#include <array>
#include <iosfwd>
#include <string>
#include <vector>

namespace itk
{
/** \class RadiativeGaussianSet
 * \brief N radiative 3D Gaussians, 11 numbers each, in one flat parameter vector.
 *
 * Gaussian i occupies parameters [11 i, 11 i + 11):
 *  - 0: central density rho (attenuation, 1/mm; rho(x) peaks at rho at the centre),
 *  - 1..3: centre p (world or CT physical coordinates, mm),
 *  - 4..7: rotation quaternion q = (w, x, y, z), normalised on use,
 *  - 8..10: log-scales s (natural log of the standard deviations in mm along
 *    the rotated axes), so that Sigma = R(q) diag(exp(2 s)) R(q)^T.
 * The density of the set is rho(x) = sum_i rho_i exp(-1/2 (x-p_i)^T Sigma_i^-1 (x-p_i)).
 *
 * File format (text, ".radgs" by convention; Read() and Write()):
 * \code
 * spinereg-radgs 1
 * count N
 * # density cx cy cz qw qx qy qz log_sx log_sy log_sz
 * <11 numbers>            (N lines, %.17g)
 * \endcode
 * Lines starting with '#' are comments anywhere after the first line.
 *
 * Validate() refuses a non-finite value, a negative density, a quaternion of
 * (near) zero length, and a degenerate covariance: a scale below
 * GetMinimumScale() (1e-3 mm) or above GetMaximumScale() (1e4 mm), or an
 * anisotropy (largest / smallest scale) above 1e4.
 *
 * This is a value class (copyable).
 * \ingroup SpineRegRadiativeGaussians
 */
class SpineRegRadiativeGaussians_EXPORT RadiativeGaussianSet
{
public:
  static constexpr unsigned int ParametersPerGaussian = 11;
  enum ParameterOffset : unsigned int
  {
    Density = 0,
    CenterX = 1,
    QuaternionW = 4,
    LogScaleX = 8
  };

  /** One Gaussian as a small struct (for building sets by hand). */
  struct Gaussian
  {
    double                Density{ 0.0 };
    std::array<double, 3> Center{ { 0.0, 0.0, 0.0 } };
    std::array<double, 4> Quaternion{ { 1.0, 0.0, 0.0, 0.0 } };
    std::array<double, 3> LogScale{ { 0.0, 0.0, 0.0 } };
  };

  RadiativeGaussianSet() = default;

  /** Number of Gaussians. */
  unsigned int
  GetNumberOfGaussians() const
  {
    return static_cast<unsigned int>(m_Parameters.size() / ParametersPerGaussian);
  }
  bool
  Empty() const
  {
    return m_Parameters.empty();
  }

  /** Appends one Gaussian (not validated until Validate()). */
  void
  AddGaussian(const Gaussian & g);
  /** Gaussian i as a struct. \param i index, < GetNumberOfGaussians(). */
  Gaussian
  GetGaussian(unsigned int i) const;
  /** Replaces Gaussian i. */
  void
  SetGaussian(unsigned int i, const Gaussian & g);
  void
  Clear()
  {
    m_Parameters.clear();
  }

  /** The flat parameter vector (11 per Gaussian, see the class comment). */
  const std::vector<double> &
  GetParameters() const
  {
    return m_Parameters;
  }
  std::vector<double> &
  GetParameters()
  {
    return m_Parameters;
  }
  /** Replaces all parameters; the size must be a multiple of 11. */
  void
  SetParameters(const std::vector<double> & parameters);

  /** Pointer to the 11 numbers of Gaussian i. */
  const double *
  GetGaussianParameters(unsigned int i) const
  {
    return m_Parameters.data() + static_cast<size_t>(i) * ParametersPerGaussian;
  }
  double *
  GetGaussianParameters(unsigned int i)
  {
    return m_Parameters.data() + static_cast<size_t>(i) * ParametersPerGaussian;
  }

  /** Throws an itk::ExceptionObject naming the first bad Gaussian and what is wrong. */
  void
  Validate() const;
  /** Normalises every quaternion to unit length (and w >= 0). */
  void
  NormalizeQuaternions();

  static double
  GetMinimumScale()
  {
    return 1e-3;
  }
  static double
  GetMaximumScale()
  {
    return 1e4;
  }

  /** The set moved rigidly: every point x becomes T(x) (centres move, rotations
   * compose). Throws unless T's matrix is a rotation (orthonormal, det +1, 1e-6).
   * \param transform any 3D transform with an affine matrix and offset (Euler3D, Versor...). */
  RadiativeGaussianSet
  Transformed(const spinereg::RigidTransformType * transform) const;

  /** Axis-aligned physical bounding box of the k-sigma ellipsoids.
   * \param k cut-off in standard deviations.
   * \param lower, upper receive the box corners; throws on an empty set. */
  void
  ComputeBoundingBox(double k, std::array<double, 3> & lower, std::array<double, 3> & upper) const;

  /** Density-weighted centre (rho_i times det(Sigma_i)^1/2 weights). */
  std::array<double, 3>
  ComputeCentroid() const;

  /** Density of the set at a physical point (all Gaussians, no cut-off): the
   * reference the voxelizer is tested against. */
  double
  Evaluate(const std::array<double, 3> & x) const;

  /** Writes the text format atomically; throws on failure. */
  void
  Write(const std::string & fileName) const;
  /** Reads the text format; throws naming the file and line on any problem,
   * and validates the result. */
  static RadiativeGaussianSet
  Read(const std::string & fileName);
  /** The text format in a string / from a stream (where names the source in errors). */
  std::string
  ToString() const;
  static RadiativeGaussianSet
  FromStream(std::istream & is, const std::string & where);

private:
  std::vector<double> m_Parameters;
};

SpineRegRadiativeGaussians_EXPORT std::ostream &
                                  operator<<(std::ostream & os, const RadiativeGaussianSet & set);

} // namespace itk

#endif
