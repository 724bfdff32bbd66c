"""``dropswell equilibrium``: swelling equilibrium in pure solvent."""

HELP = "equilibrium swelling J_eq and stretch in pure solvent (free or laterally constrained)"
TAKES_CASE = True


def add_arguments(parser):
    parser.add_argument(
        "--constraint", choices=("free", "lateral"), default="free",
        help="free: stress-free isotropic swelling (stretch = J^(1/3)); "
             "lateral: bonded layer at the reference lateral stretch (stretch = thickness stretch)",
    )
    parser.add_argument(
        "--solvent-potential", default="0 J/mol", metavar="MU",
        help="chemical potential of the solvent, e.g. '-100 J/mol' (default 0: pure liquid)",
    )


def execute(args):
    from hierarchy.equilibrium import equilibrium_stretch, equilibrium_swelling
    from hierarchy.units import parse_quantity, registry

    mu = _parse_potential(args.solvent_potential)
    material = args.case.material
    J = equilibrium_swelling(material, args.constraint, mu)
    return {
        "material": material.name,
        "constraint": args.constraint,
        "solvent_potential_J_per_mol": mu,
        "J_eq": J,
        "stretch_eq": equilibrium_stretch(material, J, args.constraint),
        "chi": material.chi,
        "shear_modulus_Pa": material.shear_modulus,
    }


def _parse_potential(text):
    from hierarchy.errors import InputError
    from hierarchy.units import registry

    try:
        quantity = registry().Quantity(text)
        if getattr(quantity, "dimensionless", True):
            return float(getattr(quantity, "magnitude", quantity))
        return float(quantity.to("J/mol").magnitude)
    except Exception:
        raise InputError("--solvent-potential", text, "a chemical potential such as '-100 J/mol' or a number in J/mol") from None
