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
    from hierarchy.units import parse_quantity

    mu = parse_quantity(args.solvent_potential, "chemical_potential", "--solvent-potential")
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

